// The view layer: display sampling (quotas and even thinning), the point splatter's projection
// and z-buffer, and PNG round trips through libpng, checked against closed forms.

#include <gtest/gtest.h>

#include <numeric>
#include <set>

#include "mapdiff/view/display_sample.hpp"
#include "mapdiff/view/image.hpp"
#include "mapdiff/view/overview.hpp"
#include "mapdiff/view/splat.hpp"

namespace mapdiff::view {
namespace {

std::size_t sum(const std::vector<std::size_t>& v) {
    return std::accumulate(v.begin(), v.end(), std::size_t{0});
}

TEST(DisplayQuota, EverythingWhenItFits) {
    const LayerSize layers[] = {{1000, false}, {30, true}, {20, true}};
    EXPECT_EQ(display_quota(layers, 5000), (std::vector<std::size_t>{1000, 30, 20}));
}

TEST(DisplayQuota, ChangedPointsFirstThenTheRest) {
    const LayerSize layers[] = {{1'000'000, false}, {300, true}, {200, true}, {500'000, false}};
    const auto q = display_quota(layers, 10'500);
    EXPECT_EQ(q[1], 300u);
    EXPECT_EQ(q[2], 200u);
    // The 10'000 left are shared 2 : 1 by size.
    EXPECT_EQ(q[0], 6667u);
    EXPECT_EQ(q[3], 3333u);
    EXPECT_EQ(sum(q), 10'500u);
}

TEST(DisplayQuota, TooManyChangedPointsShareTheBudgetAndNothingElseIsShown) {
    const LayerSize layers[] = {{900, false}, {3000, true}, {1000, true}};
    const auto q = display_quota(layers, 1001);
    EXPECT_EQ(q[0], 0u);
    EXPECT_EQ(q[1] + q[2], 1001u);
    EXPECT_EQ(q[1], 751u);  // 750.75 and 250.25: the larger remainder gets the extra point
    EXPECT_EQ(q[2], 250u);
}

TEST(DisplayQuota, SumsToTheBudgetAndNeverExceedsALayer) {
    for (std::size_t budget : {0u, 1u, 7u, 99u, 1234u, 5000u}) {
        const LayerSize layers[] = {{17, true}, {1, true}, {999, false}, {3, false}, {0, false}};
        const auto q = display_quota(layers, budget);
        EXPECT_EQ(sum(q), std::min<std::size_t>(budget, 1020)) << budget;
        for (std::size_t i = 0; i < q.size(); ++i) EXPECT_LE(q[i], layers[i].total);
        if (budget >= 18) {
            EXPECT_EQ(q[0] + q[1], 18u);
        }
    }
}

TEST(EvenIndices, SpreadAscendingDistinctDeterministic) {
    const auto idx = even_indices(1000, 7);
    ASSERT_EQ(idx.size(), 7u);
    EXPECT_EQ(idx.front(), 0u);
    for (std::size_t k = 0; k < idx.size(); ++k) EXPECT_EQ(idx[k], k * 1000 / 7);
    EXPECT_EQ(std::set<std::uint32_t>(idx.begin(), idx.end()).size(), 7u);
    EXPECT_EQ(even_indices(5, 10), (std::vector<std::uint32_t>{0, 1, 2, 3, 4}));
    EXPECT_TRUE(even_indices(5, 0).empty());
}

TEST(Splat, TopDownProjectsByScaleAboutTheCentre) {
    const Eigen::AlignedBox3f box(Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(10, 5, 2));
    const View v = top_down_view(box, 200, 100);
    // 10 m x 5 m into 200 x 100 px at 95 %: 19 px per metre, centre (5, 2.5) at (100, 50).
    EXPECT_FLOAT_EQ(v.scale_px, 19.0f);
    Eigen::Vector2f px;
    float depth;
    ASSERT_TRUE(project(v, {7, 3.5f, 1}, px, depth));
    EXPECT_NEAR(px.x(), 100 + 2 * 19, 1e-3);
    EXPECT_NEAR(px.y(), 50 - 1 * 19, 1e-3);  // y up in the world is up in the picture
    EXPECT_NEAR(depth, 2.0f, 1e-5);          // camera 1 m above the top, point 1 m below it
}

TEST(Splat, PerspectiveKeepsTheBoxInThePictureAndCentred) {
    const Eigen::AlignedBox3f box(Eigen::Vector3f(-3, -2, 0), Eigen::Vector3f(3, 2, 2));
    const View v = perspective_view(box, 400, 300);
    Eigen::Vector2f px;
    float depth;
    ASSERT_TRUE(project(v, box.center(), px, depth));
    EXPECT_NEAR(px.x(), 200, 1e-2);
    EXPECT_NEAR(px.y(), 150, 1e-2);
    for (int c = 0; c < 8; ++c) {
        const auto corner = box.corner(static_cast<Eigen::AlignedBox3f::CornerType>(c));
        ASSERT_TRUE(project(v, corner, px, depth));
        EXPECT_GE(px.x(), 0);
        EXPECT_LT(px.x(), 400);
        EXPECT_GE(px.y(), 0);
        EXPECT_LT(px.y(), 300);
    }
}

TEST(Splat, NearestPointWinsWhateverTheDrawingOrder) {
    const Eigen::AlignedBox3f box(Eigen::Vector3f(-1, -1, 0), Eigen::Vector3f(1, 1, 1));
    const View v = top_down_view(box, 50, 50);
    const Rgb red{255, 0, 0}, blue{0, 0, 255};
    const std::vector<Eigen::Vector3f> high{{0, 0, 1}}, low{{0, 0, 0}};
    for (bool high_first : {true, false}) {
        Canvas c(50, 50, Rgb{});
        if (high_first) splat(c, v, high, std::span(&red, 1), {1, 0});
        splat(c, v, low, std::span(&blue, 1), {1, 0});
        if (!high_first) splat(c, v, high, std::span(&red, 1), {1, 0});
        EXPECT_EQ(c.image.at(25, 25), red);
        EXPECT_EQ(c.image.at(24, 24), red);    // a 3 x 3 square
        EXPECT_EQ(c.image.at(22, 25), Rgb{});  // not beyond it
    }
    // A depth bias lets a point win a tie.
    Canvas c(50, 50, Rgb{});
    splat(c, v, low, std::span(&red, 1), {1, 0});
    splat(c, v, low, std::span(&blue, 1), {1, 0.01f});
    EXPECT_EQ(c.image.at(25, 25), blue);
}

TEST(Png, RoundTripsExactly) {
    Image img(37, 11, Rgb{1, 2, 3});
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x)
            img.set(x, y, {std::uint8_t(x * 7), std::uint8_t(y * 23), std::uint8_t(x ^ y)});
    auto png = encode_png(img);
    ASSERT_TRUE(png.ok()) << png.error().message;
    EXPECT_EQ((*png)[1], 'P');
    auto back = decode_png(*png);
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->width, 37);
    EXPECT_EQ(back->height, 11);
    EXPECT_EQ(back->rgb, img.rgb);
    const std::vector<std::uint8_t> junk{1, 2, 3, 4};
    EXPECT_FALSE(decode_png(junk).ok());
}

TEST(Overview, TwoPanelsEachShowingTheColouredLayers) {
    std::vector<Eigen::Vector3f> floor, cube;
    for (int i = 0; i < 100; ++i)
        for (int j = 0; j < 100; ++j) floor.emplace_back(i * 0.1f, j * 0.1f, 0.0f);
    for (int i = 0; i < 10; ++i)
        for (int j = 0; j < 10; ++j) cube.emplace_back(4 + i * 0.1f, 4 + j * 0.1f, 1.0f);
    const Rgb green{57, 196, 90};
    const OverviewLayer layers[] = {{floor, {200, 200, 200}, true, {1, 0}},
                                    {cube, green, false, {2, 0.3f}}};
    OverviewConfig cfg;
    cfg.panel_width_px = 160;
    cfg.panel_height_px = 120;
    const Image img = render_overview(layers, cfg);
    ASSERT_EQ(img.width, 320);
    ASSERT_EQ(img.height, 120);
    std::size_t green_left = 0, green_right = 0, grey = 0;
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) {
            const Rgb c = img.at(x, y);
            if (c == green) ++(x < 160 ? green_left : green_right);
            if (c.r == c.g && c.g == c.b && c.r > 100) ++grey;
        }
    EXPECT_GT(green_left, 50u);
    EXPECT_GT(green_right, 20u);
    EXPECT_GT(grey, 5000u);
    // Top-down: the cube spans x, y in [4, 4.9] of a 0 .. 9.9 floor, so the picture's centre is
    // just beside it and its middle (4.45, 4.45) is green.
    const View v = top_down_view(robust_bounds(floor), 160, 120);
    Eigen::Vector2f px;
    float depth;
    ASSERT_TRUE(project(v, {4.45f, 4.45f, 1.0f}, px, depth));
    EXPECT_EQ(img.at(int(px.x()), int(px.y())), green);
}

}  // namespace
}  // namespace mapdiff::view
