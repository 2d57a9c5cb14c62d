#include "mapdiff/sim/demo_scene.hpp"

#include <algorithm>
#include <random>

namespace mapdiff::sim {

namespace {

constexpr float kRoomX = 8.0f, kRoomY = 6.0f, kRoomZ = 2.8f;

struct Sampler {
    std::mt19937 rng;
    double points_per_m2;
    std::normal_distribution<float> noise;

    // Uniform samples on the axis-aligned rectangle spanned from `corner` along axes u and v
    // (0 = x, 1 = y, 2 = z), skipping those inside any of `holes` (surfaces hidden by a box).
    void rectangle(const Eigen::Vector3f& corner,
                   int u,
                   float length_u,
                   int v,
                   float length_v,
                   const std::vector<DemoObject>& holes,
                   PointCloud& out,
                   std::vector<std::uint8_t>& truth,
                   std::uint8_t label) {
        std::uniform_real_distribution<float> unit(0.0f, 1.0f);
        const auto count = static_cast<std::size_t>(points_per_m2 * length_u * length_v);
        for (std::size_t i = 0; i < count; ++i) {
            Eigen::Vector3f p = corner;
            p[u] += unit(rng) * length_u;
            p[v] += unit(rng) * length_v;
            const bool hidden = std::any_of(holes.begin(), holes.end(), [&](const DemoObject& o) {
                return (p.array() > o.box_min.array() - 1e-3f).all() &&
                       (p.array() < o.box_max.array() + 1e-3f).all();
            });
            if (hidden) continue;
            out.points.push_back(p + Eigen::Vector3f(noise(rng), noise(rng), noise(rng)));
            truth.push_back(label);
        }
    }

    // The five faces of a box standing on the floor (the bottom face is never seen).
    void box(const DemoObject& o,
             PointCloud& out,
             std::vector<std::uint8_t>& truth,
             std::uint8_t label) {
        const Eigen::Vector3f a = o.box_min, s = o.box_max - o.box_min;
        rectangle({a.x(), a.y(), o.box_max.z()}, 0, s.x(), 1, s.y(), {}, out, truth, label);
        rectangle(a, 0, s.x(), 2, s.z(), {}, out, truth, label);
        rectangle({a.x(), o.box_max.y(), a.z()}, 0, s.x(), 2, s.z(), {}, out, truth, label);
        rectangle(a, 1, s.y(), 2, s.z(), {}, out, truth, label);
        rectangle({o.box_max.x(), a.y(), a.z()}, 1, s.y(), 2, s.z(), {}, out, truth, label);
    }

    // Floor, walls and every object present in this epoch; objects whose change is `changed`
    // get label 1.
    void epoch(const std::vector<DemoObject>& present,
               DemoObject::Change changed,
               PointCloud& out,
               std::vector<std::uint8_t>& truth) {
        rectangle({0, 0, 0}, 0, kRoomX, 1, kRoomY, present, out, truth, 0);
        rectangle({0, 0, 0}, 0, kRoomX, 2, kRoomZ, present, out, truth, 0);
        rectangle({0, kRoomY, 0}, 0, kRoomX, 2, kRoomZ, present, out, truth, 0);
        rectangle({0, 0, 0}, 1, kRoomY, 2, kRoomZ, present, out, truth, 0);
        rectangle({kRoomX, 0, 0}, 1, kRoomY, 2, kRoomZ, present, out, truth, 0);
        for (const auto& o : present) box(o, out, truth, o.change == changed ? 1 : 0);
        out.width = static_cast<std::uint32_t>(out.points.size());
    }
};

std::vector<DemoObject> furniture() {
    using C = DemoObject::Change;
    return {
        {"table", {1.0f, 1.0f, 0.0f}, {2.6f, 1.9f, 0.75f}, C::None},
        {"cabinet", {6.9f, 0.2f, 0.0f}, {7.8f, 0.8f, 1.9f}, C::None},
        {"column", {3.8f, 3.6f, 0.0f}, {4.2f, 4.0f, 2.8f}, C::None},
        {"crate (removed)", {5.0f, 4.5f, 0.0f}, {5.6f, 5.1f, 0.5f}, C::Removed},
        {"box (added)", {2.0f, 4.2f, 0.0f}, {2.4f, 4.6f, 0.4f}, C::Added},
    };
}

}  // namespace

DemoScene make_demo_scene(const DemoSceneConfig& config) {
    DemoScene scene;
    scene.objects = furniture();
    std::vector<DemoObject> before, after;
    for (const auto& o : scene.objects) {
        if (o.change != DemoObject::Change::Added) before.push_back(o);
        if (o.change != DemoObject::Change::Removed) after.push_back(o);
    }
    Sampler sampler{
        std::mt19937(config.seed), config.points_per_m2,
        std::normal_distribution<float>(0.0f, static_cast<float>(config.noise_sigma_m))};
    sampler.epoch(before, DemoObject::Change::Removed, scene.reference, scene.reference_truth);
    sampler.epoch(after, DemoObject::Change::Added, scene.scan, scene.scan_truth);
    return scene;
}

}  // namespace mapdiff::sim
