// LAS reader and writer against files assembled byte by byte here from the LAS 1.4 R15
// specification tables (sections 2.4-2.7), independently of the writer under test.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "mapdiff/io/cloud_io.hpp"

namespace mapdiff::io {
namespace {

template <class T>
void put(std::string& s, std::size_t at, T v) {
    if (s.size() < at + sizeof(T)) s.resize(at + sizeof(T), '\0');
    std::memcpy(s.data() + at, &v, sizeof(T));
}

template <class T>
T get(const std::string& s, std::size_t at) {
    T v;
    std::memcpy(&v, s.data() + at, sizeof(T));
    return v;
}

constexpr std::uint16_t kLength[11] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};

// Every attribute a record can carry, filled with values that depend on the point index.
struct Pt {
    std::int32_t X, Y, Z;
    std::uint16_t intensity;
    std::uint8_t ret, nret, sdf, eof, cls, syn, kp, wh, overlap, channel;
    std::int16_t angle;
    std::uint8_t user;
    std::uint16_t psid;
    double gps;
    std::uint16_t r, g, b, nir;
    std::uint8_t wp_index;
    std::uint64_t wp_offset;
    std::uint32_t wp_size;
    float wp_loc, xt, yt, zt;
};

Pt make_point(int i, int format) {
    const bool ext = format >= 6;
    Pt p{};
    p.X = 1000 * i - 7;
    p.Y = -333 * i + 12345;
    p.Z = 17 * i * i;
    p.intensity = static_cast<std::uint16_t>(40000 + 97 * i);
    p.ret = static_cast<std::uint8_t>(1 + i % (ext ? 15 : 7));
    p.nret = static_cast<std::uint8_t>(ext ? 15 : 7);
    p.sdf = static_cast<std::uint8_t>(i % 2);
    p.eof = static_cast<std::uint8_t>((i / 2) % 2);
    p.cls = static_cast<std::uint8_t>(ext ? (200 + i) % 256 : (2 + 3 * i) % 32);
    p.syn = static_cast<std::uint8_t>(i % 3 == 0);
    p.kp = static_cast<std::uint8_t>(i % 3 == 1);
    p.wh = static_cast<std::uint8_t>(i % 4 == 0);
    p.overlap = ext ? static_cast<std::uint8_t>(i % 5 == 0) : 0;
    p.channel = ext ? static_cast<std::uint8_t>(i % 4) : 0;
    p.angle = static_cast<std::int16_t>(ext ? -15000 + 1111 * i : -90 + 13 * i);
    p.user = static_cast<std::uint8_t>(250 - i);
    p.psid = static_cast<std::uint16_t>(7000 + i);
    p.gps = 246493.478 + 0.001 * i;
    p.r = static_cast<std::uint16_t>(65535 - i);
    p.g = static_cast<std::uint16_t>(256 * i);
    p.b = static_cast<std::uint16_t>(i);
    p.nir = static_cast<std::uint16_t>(1234 + i);
    p.wp_index = static_cast<std::uint8_t>(1 + i);
    p.wp_offset = 0x100000000ull + static_cast<std::uint64_t>(i);
    p.wp_size = static_cast<std::uint32_t>(256 + i);
    p.wp_loc = 0.5f * static_cast<float>(i);
    p.xt = -0.25f;
    p.yt = 0.125f;
    p.zt = 1.0f / 3.0f;
    return p;
}

// Section 2.7, tables 7-17.
std::string pack(const Pt& p, int format, std::size_t record_length) {
    std::string r(record_length, '\0');
    put(r, 0, p.X);
    put(r, 4, p.Y);
    put(r, 8, p.Z);
    put(r, 12, p.intensity);
    auto wave = [&](std::size_t at) {
        put(r, at, p.wp_index);
        put(r, at + 1, p.wp_offset);
        put(r, at + 9, p.wp_size);
        put(r, at + 13, p.wp_loc);
        put(r, at + 17, p.xt);
        put(r, at + 21, p.yt);
        put(r, at + 25, p.zt);
    };
    auto rgb = [&](std::size_t at) {
        put(r, at, p.r);
        put(r, at + 2, p.g);
        put(r, at + 4, p.b);
    };
    if (format <= 5) {
        put(r, 14, static_cast<std::uint8_t>(p.ret | p.nret << 3 | p.sdf << 6 | p.eof << 7));
        put(r, 15, static_cast<std::uint8_t>(p.cls | p.syn << 5 | p.kp << 6 | p.wh << 7));
        put(r, 16, static_cast<std::int8_t>(p.angle));
        put(r, 17, p.user);
        put(r, 18, p.psid);
        if (format == 1 || format >= 3) put(r, 20, p.gps);
        if (format == 2) rgb(20);
        if (format == 3 || format == 5) rgb(28);
        if (format == 4) wave(28);
        if (format == 5) wave(34);
    } else {
        put(r, 14, static_cast<std::uint8_t>(p.ret | p.nret << 4));
        put(r, 15,
            static_cast<std::uint8_t>(p.syn | p.kp << 1 | p.wh << 2 | p.overlap << 3 |
                                      p.channel << 4 | p.sdf << 6 | p.eof << 7));
        put(r, 16, p.cls);
        put(r, 17, p.user);
        put(r, 18, p.angle);
        put(r, 20, p.psid);
        put(r, 22, p.gps);
        if (format == 7 || format == 8 || format == 10) rgb(30);
        if (format == 8 || format == 10) put(r, 36, p.nir);
        if (format == 9) wave(30);
        if (format == 10) wave(38);
    }
    return r;
}

struct Vlr {
    std::string user;
    std::uint16_t id;
    std::string payload;
};

// Public header block, section 2.4 (table 3), then VLRs, then the records.
struct LasFile {
    int minor = 2;
    int format = 0;
    std::size_t record_length = 0;  // 0: standard
    double scale[3] = {0.01, 0.01, 0.01};
    double offset[3] = {0, 0, 0};
    std::vector<std::string> records;
    std::vector<Vlr> vlrs;
    std::int64_t claimed_count = -1;  // -1: the real count

    std::size_t length() const { return record_length ? record_length : kLength[format]; }
    void add(const Pt& p) { records.push_back(pack(p, format, length())); }
    void add_raw(std::string r) { records.push_back(std::move(r)); }

    std::string bytes() const {
        const std::size_t header = minor >= 4 ? 375 : minor == 3 ? 235 : 227;
        std::string s(header, '\0');
        std::memcpy(s.data(), "LASF", 4);
        s[24] = 1;
        s[25] = static_cast<char>(minor);
        std::memcpy(s.data() + 26, "test", 4);
        put(s, 94, static_cast<std::uint16_t>(header));
        std::size_t vlr_bytes = 0;
        for (const Vlr& v : vlrs) vlr_bytes += 54 + v.payload.size();
        put(s, 96, static_cast<std::uint32_t>(header + vlr_bytes));
        put(s, 100, static_cast<std::uint32_t>(vlrs.size()));
        s[104] = static_cast<char>(format);
        put(s, 105, static_cast<std::uint16_t>(length()));
        const std::uint64_t count =
            claimed_count >= 0 ? static_cast<std::uint64_t>(claimed_count) : records.size();
        put(s, 107, static_cast<std::uint32_t>(minor >= 4 && format >= 6 ? 0 : count));
        for (int a = 0; a < 3; ++a) {
            put(s, 131 + 8 * a, scale[a]);
            put(s, 155 + 8 * a, offset[a]);
        }
        if (minor >= 4) put(s, 247, count);
        for (const Vlr& v : vlrs) {
            std::string h(54, '\0');
            std::memcpy(h.data() + 2, v.user.data(), std::min<std::size_t>(16, v.user.size()));
            put(h, 18, v.id);
            put(h, 20, static_cast<std::uint16_t>(v.payload.size()));
            s += h;
            s += v.payload;
        }
        for (const auto& r : records) s += r;
        return s;
    }
};

// One Extra Bytes descriptor (section 2.5.4, table 24).
std::string extra_descriptor(
    const std::string& name, int data_type, int options = 0, double scale = 0, double offset = 0) {
    std::string d(192, '\0');
    d[2] = static_cast<char>(data_type);
    d[3] = static_cast<char>(options);
    std::memcpy(d.data() + 4, name.data(), name.size());
    put(d, 112, scale);
    put(d, 136, offset);
    return d;
}

PointCloud parse_ok(const std::string& bytes, const char* what = "test.las") {
    auto r = parse_las(bytes, what);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    return r.ok() ? std::move(r).value() : PointCloud{};
}

double field_value(const PointCloud& c, const char* name, std::size_t i) {
    const Field* f = c.field(name);
    EXPECT_NE(f, nullptr) << "missing field " << name;
    return f ? f->get(i) : std::nan("");
}

void expect_point(const PointCloud& c, std::size_t i, const Pt& p, int format) {
    EXPECT_EQ(field_value(c, "intensity", i), p.intensity);
    EXPECT_EQ(field_value(c, "return_number", i), p.ret);
    EXPECT_EQ(field_value(c, "number_of_returns", i), p.nret);
    EXPECT_EQ(field_value(c, "scan_direction_flag", i), p.sdf);
    EXPECT_EQ(field_value(c, "edge_of_flight_line", i), p.eof);
    EXPECT_EQ(field_value(c, "classification", i), p.cls);
    EXPECT_EQ(field_value(c, "synthetic", i), p.syn);
    EXPECT_EQ(field_value(c, "key_point", i), p.kp);
    EXPECT_EQ(field_value(c, "withheld", i), p.wh);
    EXPECT_EQ(field_value(c, "user_data", i), p.user);
    EXPECT_EQ(field_value(c, "point_source_id", i), p.psid);
    if (format <= 5) {
        EXPECT_EQ(c.field("scan_angle")->type, ScalarType::Int8);
        EXPECT_EQ(field_value(c, "scan_angle", i), static_cast<std::int8_t>(p.angle));
    } else {
        EXPECT_EQ(c.field("scan_angle")->type, ScalarType::Int16);
        EXPECT_EQ(field_value(c, "scan_angle", i), p.angle);
        EXPECT_EQ(field_value(c, "overlap", i), p.overlap);
        EXPECT_EQ(field_value(c, "scanner_channel", i), p.channel);
    }
    const bool gps = format == 1 || format >= 3;
    EXPECT_EQ(c.field("gps_time") != nullptr, gps);
    if (gps) {
        EXPECT_EQ(field_value(c, "gps_time", i), p.gps);
    }
    const bool rgb =
        format == 2 || format == 3 || format == 5 || format == 7 || format == 8 || format == 10;
    EXPECT_EQ(c.field("red") != nullptr, rgb);
    if (rgb) {
        EXPECT_EQ(field_value(c, "red", i), p.r);
        EXPECT_EQ(field_value(c, "green", i), p.g);
        EXPECT_EQ(field_value(c, "blue", i), p.b);
    }
    EXPECT_EQ(c.field("nir") != nullptr, format == 8 || format == 10);
    if (format == 8 || format == 10) {
        EXPECT_EQ(field_value(c, "nir", i), p.nir);
    }
    const bool wave = format == 4 || format == 5 || format == 9 || format == 10;
    EXPECT_EQ(c.field("wave_packet_offset") != nullptr, wave);
    if (wave) {
        EXPECT_EQ(field_value(c, "wave_packet_index", i), p.wp_index);
        EXPECT_EQ(c.field("wave_packet_offset")->as<std::uint64_t>()[i], p.wp_offset);
        EXPECT_EQ(field_value(c, "wave_packet_size", i), p.wp_size);
        EXPECT_EQ(field_value(c, "wave_return_point", i), p.wp_loc);
        EXPECT_EQ(field_value(c, "wave_xt", i), p.xt);
        EXPECT_EQ(field_value(c, "wave_yt", i), p.yt);
        EXPECT_EQ(field_value(c, "wave_zt", i), p.zt);
    }
}

// Integer X Y Z of record i of an encoded file.
std::array<std::int32_t, 3> raw_xyz(const std::string& file, std::size_t i) {
    const auto offset = get<std::uint32_t>(file, 96);
    const auto length = get<std::uint16_t>(file, 105);
    const std::size_t at = offset + i * length;
    return {get<std::int32_t>(file, at), get<std::int32_t>(file, at + 4),
            get<std::int32_t>(file, at + 8)};
}

void expect_same_cloud(const PointCloud& a, const PointCloud& b) {
    ASSERT_EQ(a.size(), b.size());
    EXPECT_EQ(a.origin, b.origin);
    for (std::size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a.points[i], b.points[i]) << i;
    ASSERT_EQ(a.fields.size(), b.fields.size());
    for (std::size_t k = 0; k < a.fields.size(); ++k) {
        EXPECT_EQ(a.fields[k].name, b.fields[k].name);
        EXPECT_EQ(a.fields[k].type, b.fields[k].type) << a.fields[k].name;
        EXPECT_EQ(a.fields[k].bytes, b.fields[k].bytes) << a.fields[k].name;
    }
}

struct VersionFormat {
    int minor, format;
};

std::vector<VersionFormat> all_combinations() {
    // 1.0 and 1.1: formats 0-1; 1.2: 0-3; 1.3: 0-5; 1.4: 0-10 (section 1.3 of each version).
    const int max_format[5] = {1, 1, 3, 5, 10};
    std::vector<VersionFormat> out;
    for (int minor = 0; minor <= 4; ++minor)
        for (int f = 0; f <= max_format[minor]; ++f) out.push_back({minor, f});
    return out;
}

TEST(Las, ParsesEveryVersionAndFormat) {
    for (auto [minor, format] : all_combinations()) {
        SCOPED_TRACE("LAS 1." + std::to_string(minor) + " format " + std::to_string(format));
        LasFile f;
        f.minor = minor;
        f.format = format;
        f.scale[0] = 0.01;
        f.scale[1] = 0.001;
        f.scale[2] = 0.25;
        f.offset[0] = 10;
        f.offset[1] = -20;
        f.offset[2] = 0.5;
        for (int i = 0; i < 9; ++i) f.add(make_point(i, format));
        const PointCloud c = parse_ok(f.bytes());
        ASSERT_EQ(c.size(), 9u);
        EXPECT_EQ(*c.meta("las.point_format"), std::to_string(format));
        EXPECT_EQ(*c.meta("las.version"), "1." + std::to_string(minor));
        for (int i = 0; i < 9; ++i) {
            const Pt p = make_point(i, format);
            const Eigen::Vector3d want(p.X * 0.01 + 10, p.Y * 0.001 - 20, p.Z * 0.25 + 0.5);
            EXPECT_NEAR((c.world(i) - want).norm(), 0.0, 1e-4) << i;
            EXPECT_EQ(c.points[i], (want - c.origin).cast<float>()) << i;
            expect_point(c, i, p, format);
        }
    }
}

TEST(Las, RoundTripEveryVersionAndFormat) {
    for (auto [minor, format] : all_combinations()) {
        SCOPED_TRACE("LAS 1." + std::to_string(minor) + " format " + std::to_string(format));
        LasFile f;
        f.minor = minor;
        f.format = format;
        for (int i = 0; i < 12; ++i) f.add(make_point(i, format));
        const std::string original = f.bytes();
        const PointCloud first = parse_ok(original);
        auto encoded = encode_las(first);
        ASSERT_TRUE(encoded.ok()) << encoded.error().message;
        EXPECT_EQ(get<std::uint8_t>(*encoded, 25), minor);
        EXPECT_EQ(get<std::uint8_t>(*encoded, 104), format);
        EXPECT_EQ(get<std::uint16_t>(*encoded, 105), kLength[format]);  // no extra bytes added
        for (std::size_t i = 0; i < 12; ++i) EXPECT_EQ(raw_xyz(*encoded, i), raw_xyz(original, i));
        const PointCloud second = parse_ok(*encoded);
        expect_same_cloud(first, second);
    }
}

TEST(Las, LargeOffsetKeepsMillimetres) {
    LasFile f;
    f.minor = 4;
    f.format = 6;
    f.scale[0] = f.scale[1] = f.scale[2] = 0.001;
    f.offset[0] = 5e5;
    f.offset[1] = 5e6;
    f.offset[2] = 100;
    std::mt19937 rng(7);
    std::uniform_int_distribution<std::int32_t> d(-900000, 900000);  // +-900 m around the offset
    std::vector<Pt> pts;
    for (int i = 0; i < 500; ++i) {
        Pt p = make_point(i, 6);
        p.X = d(rng);
        p.Y = d(rng);
        p.Z = d(rng) / 10;
        pts.push_back(p);
        f.add(p);
    }
    const std::string bytes = f.bytes();
    const PointCloud c = parse_ok(bytes);
    ASSERT_EQ(c.size(), pts.size());
    EXPECT_GT(c.origin.x(), 4e5);
    EXPECT_GT(c.origin.y(), 4e6);
    for (std::size_t i = 0; i < pts.size(); ++i) {
        const Eigen::Vector3d want(pts[i].X * 0.001 + 5e5, pts[i].Y * 0.001 + 5e6,
                                   pts[i].Z * 0.001 + 100);
        EXPECT_LT((c.world(i) - want).cwiseAbs().maxCoeff(), 1e-4) << i;  // float32 near origin
    }
    auto encoded = encode_las(c);
    ASSERT_TRUE(encoded.ok());
    for (std::size_t i = 0; i < pts.size(); ++i) EXPECT_EQ(raw_xyz(*encoded, i), raw_xyz(bytes, i));
    expect_same_cloud(c, parse_ok(*encoded));
}

TEST(Las, ExtraBytesDescribedByVlr) {
    LasFile f;
    f.minor = 4;
    f.format = 6;
    f.record_length = 30 + 4 + 2 + 6 + 1;  // float32, int16, uint16[3], one undescribed byte
    std::string descriptors = extra_descriptor("amplitude", 9) + extra_descriptor("echo", 4) +
                              extra_descriptor("vec", 23, 8, 0.5);
    f.vlrs.push_back({"LASF_Spec", 4, descriptors});
    for (int i = 0; i < 4; ++i) {
        std::string r = pack(make_point(i, 6), 6, f.record_length);
        put(r, 30, 1.5f * static_cast<float>(i));
        put(r, 34, static_cast<std::int16_t>(-100 * i));
        for (int k = 0; k < 3; ++k) put(r, 36 + 2 * k, static_cast<std::uint16_t>(10 * i + k));
        put(r, 42, static_cast<std::uint8_t>(200 + i));
        f.add_raw(r);
    }
    const PointCloud c = parse_ok(f.bytes());
    ASSERT_EQ(c.size(), 4u);
    ASSERT_NE(c.field("amplitude"), nullptr);
    EXPECT_EQ(c.field("amplitude")->type, ScalarType::Float32);
    EXPECT_EQ(c.field("echo")->type, ScalarType::Int16);
    EXPECT_EQ(c.field("vec_2")->type, ScalarType::UInt16);
    EXPECT_EQ(c.field("extra_12")->type, ScalarType::UInt8);
    ASSERT_NE(c.meta("las.extra.vec_0.scale"), nullptr);
    EXPECT_EQ(*c.meta("las.extra.vec_0.scale"), "0.5");
    for (int i = 0; i < 4; ++i) {
        EXPECT_EQ(field_value(c, "amplitude", i), 1.5 * i);
        EXPECT_EQ(field_value(c, "echo", i), -100 * i);
        EXPECT_EQ(field_value(c, "vec_1", i), 10 * i + 1);
        EXPECT_EQ(field_value(c, "extra_12", i), 200 + i);
        expect_point(c, i, make_point(i, 6), 6);
    }
    auto encoded = encode_las(c);
    ASSERT_TRUE(encoded.ok());
    const PointCloud back = parse_ok(*encoded);
    expect_same_cloud(c, back);
    EXPECT_EQ(*back.meta("las.extra.vec_0.scale"), "0.5");
}

TEST(Las, ExtraBytesWithoutVlrAreRawBytes) {
    LasFile f;
    f.format = 1;
    f.record_length = 28 + 3;
    for (int i = 0; i < 3; ++i) {
        std::string r = pack(make_point(i, 1), 1, f.record_length);
        r[28] = static_cast<char>(i);
        r[29] = 'a';
        r[30] = static_cast<char>(0xff);
        f.add_raw(r);
    }
    const PointCloud c = parse_ok(f.bytes());
    for (int i = 0; i < 3; ++i) {
        EXPECT_EQ(field_value(c, "extra_0", i), i);
        EXPECT_EQ(field_value(c, "extra_1", i), 'a');
        EXPECT_EQ(field_value(c, "extra_2", i), 255);
    }
    auto encoded = encode_las(c);
    ASSERT_TRUE(encoded.ok());
    EXPECT_EQ(get<std::uint16_t>(*encoded, 105), 31);
    expect_same_cloud(c, parse_ok(*encoded));
}

TEST(Las, WriterDefaultsKeepArbitraryFields) {
    PointCloud c;
    c.origin = Eigen::Vector3d(637000, 851000, 0);
    c.resize(5);
    for (std::size_t i = 0; i < 5; ++i)
        c.points[i] = Eigen::Vector3f(0.001f * static_cast<float>(i * 1234), -250.5f, 400.125f);
    c.add_field("change", ScalarType::UInt8);
    c.add_field("score", ScalarType::Float32);
    c.add_field("red", ScalarType::UInt16);
    c.add_field("green", ScalarType::UInt16);
    c.add_field("blue", ScalarType::UInt16);
    c.add_field("intensity", ScalarType::Float32);     // not integral: goes to extra bytes
    c.add_field("classification", ScalarType::Int32);  // integral: fits the standard slot
    Field& change = *c.field("change");
    Field& score = *c.field("score");
    Field& red = *c.field("red");
    Field& intensity = *c.field("intensity");
    Field& cls = *c.field("classification");
    for (std::size_t i = 0; i < 5; ++i) {
        change.set(i, static_cast<double>(i % 2));
        score.set(i, 0.1 * static_cast<double>(i));
        red.set(i, 1000.0 * static_cast<double>(i));
        intensity.set(i, 0.5 + static_cast<double>(i));
        cls.set(i, 2.0 + static_cast<double>(i));
    }
    auto encoded = encode_las(c);
    ASSERT_TRUE(encoded.ok()) << encoded.error().message;
    EXPECT_EQ(get<std::uint8_t>(*encoded, 25), 4);   // LAS 1.4
    EXPECT_EQ(get<std::uint8_t>(*encoded, 104), 7);  // RGB present: format 7
    EXPECT_EQ(get<double>(*encoded, 131), 0.001);
    EXPECT_EQ(get<double>(*encoded, 155), 637000.0);
    EXPECT_EQ(get<std::uint64_t>(*encoded, 247), 5u);
    const PointCloud back = parse_ok(*encoded);
    ASSERT_EQ(back.size(), 5u);
    for (std::size_t i = 0; i < 5; ++i) {
        EXPECT_LT((back.world(i) - c.world(i)).cwiseAbs().maxCoeff(), 0.0005 + 1e-6);
        EXPECT_EQ(field_value(back, "change", i), i % 2);
        EXPECT_EQ(back.field("score")->as<float>()[i], score.as<float>()[i]);
        EXPECT_EQ(field_value(back, "red", i), 1000.0 * static_cast<double>(i));
        EXPECT_EQ(field_value(back, "intensity", i), 0.5 + static_cast<double>(i));
        EXPECT_EQ(field_value(back, "classification", i), 2.0 + static_cast<double>(i));
    }
    EXPECT_EQ(back.field("change")->type, ScalarType::UInt8);
    EXPECT_EQ(back.field("intensity")->type, ScalarType::Float32);
    EXPECT_EQ(back.field("classification")->type, ScalarType::UInt8);
    // And from then on the round trip is exact.
    auto again = encode_las(back);
    ASSERT_TRUE(again.ok());
    expect_same_cloud(back, parse_ok(*again));
}

TEST(Las, OtherVlrsAreCopiedBack) {
    LasFile f;
    f.format = 3;
    f.vlrs.push_back(
        {"LASF_Projection", 34735, std::string("\x01\x00\x01\x00\x00\x00\x00\x00", 8)});
    f.vlrs.push_back({"custom", 7, "hello"});
    f.add(make_point(0, 3));
    const PointCloud c = parse_ok(f.bytes());
    EXPECT_EQ(*c.meta("las.vlr.0.user"), "LASF_Projection");
    EXPECT_EQ(*c.meta("las.vlr.0.id"), "34735");
    EXPECT_EQ(*c.meta("las.vlr.1.data"), "68656c6c6f");
    auto encoded = encode_las(c);
    ASSERT_TRUE(encoded.ok());
    EXPECT_EQ(get<std::uint32_t>(*encoded, 100), 2u);
    EXPECT_NE(encoded->find("hello"), std::string::npos);
    const PointCloud back = parse_ok(*encoded);
    EXPECT_EQ(back.metadata, c.metadata);
}

TEST(Las, EmptyCloudIsValid) {
    auto encoded = encode_las(PointCloud{});
    ASSERT_TRUE(encoded.ok());
    EXPECT_EQ(parse_ok(*encoded).size(), 0u);
}

TEST(Las, WriterRejectsNonFinitePoints) {
    PointCloud c;
    c.resize(2);
    c.points[1].x() = std::nanf("");
    auto encoded = encode_las(c);
    ASSERT_FALSE(encoded.ok());
    EXPECT_NE(encoded.error().message.find("point 1"), std::string::npos);
}

void expect_error(const std::string& bytes, const std::string& needle) {
    auto r = parse_las(bytes, "bad.las");
    ASSERT_FALSE(r.ok()) << "expected an error containing '" << needle << "'";
    EXPECT_EQ(r.error().message.rfind("bad.las: ", 0), 0u) << r.error().message;
    EXPECT_NE(r.error().message.find(needle), std::string::npos) << r.error().message;
}

TEST(Las, MalformedInputIsAnError) {
    LasFile f;
    f.format = 1;
    for (int i = 0; i < 10; ++i) f.add(make_point(i, 1));
    const std::string good = f.bytes();

    expect_error("", "empty file");
    expect_error("LASF", "truncated LAS header");
    expect_error(std::string(400, 'x'), "not a LAS file");
    expect_error(good.substr(0, good.size() - 1), "header says 10 points");

    std::string lie = good;
    put(lie, 107, std::uint32_t{0xffffffff});  // absurd count: must fail before allocating
    expect_error(lie, "header says 4294967295 points");

    std::string format = good;
    format[104] = 11;
    expect_error(format, "unknown point data record format 11");
    std::string laz = good;
    laz[104] = static_cast<char>(0x80 | 1);
    expect_error(laz, "LAZ compressed data is not supported");
    std::string short_record = good;
    put(short_record, 105, std::uint16_t{20});
    expect_error(short_record, "shorter than the 28 bytes");
    std::string version = good;
    version[25] = 9;
    expect_error(version, "unsupported LAS version 1.9");
    std::string scale = good;
    put(scale, 131, 0.0);
    expect_error(scale, "invalid scale");
    std::string offset = good;
    put(offset, 96, std::uint32_t{1u << 30});
    expect_error(offset, "outside the file");
    std::string vlrs = good;
    put(vlrs, 100, std::uint32_t{3});
    expect_error(vlrs, "truncated VLR 0");

    LasFile z;
    z.format = 1;
    z.vlrs.push_back({"laszip encoded", 22204, std::string(34, '\0')});
    z.add(make_point(0, 1));
    expect_error(z.bytes(), "LAZ compressed data is not supported");

    LasFile big;
    big.minor = 4;
    big.format = 6;
    big.claimed_count = std::int64_t{1} << 60;
    big.add(make_point(0, 6));
    expect_error(big.bytes(), "points but the file holds only 1");
}

TEST(Las, ThousandsOfRawExtraBytes) {
    LasFile f;
    f.format = 0;
    f.record_length = 20 + 5000;
    for (int i = 0; i < 3; ++i) f.add(make_point(i, 0));
    // Was quadratic in the field count; a regression shows as a CTest timeout, not a timed assert.
    const PointCloud c = parse_ok(f.bytes());
    EXPECT_NE(c.field("extra_4999"), nullptr);
    auto encoded = encode_las(c);
    ASSERT_FALSE(encoded.ok());
    EXPECT_NE(encoded.error().message.find("too many fields"), std::string::npos);
}

TEST(Las, CorruptedFilesNeverCrash) {
    LasFile f;
    f.minor = 4;
    f.format = 10;
    f.record_length = 67 + 4;
    f.vlrs.push_back({"LASF_Spec", 4, extra_descriptor("a", 9)});
    for (int i = 0; i < 20; ++i) f.add(make_point(i, 10));
    const std::string good = f.bytes();
    std::mt19937 rng(3);
    for (int trial = 0; trial < 3000; ++trial) {
        std::string bad = good;
        const int flips = 1 + static_cast<int>(rng() % 8);
        for (int k = 0; k < flips; ++k) bad[rng() % 600 % bad.size()] = static_cast<char>(rng());
        if (trial % 3 == 0) bad.resize(rng() % bad.size());
        auto r = parse_las(bad, "fuzz.las");
        if (r.ok()) {
            EXPECT_TRUE(check_consistency(*r).empty());
        }
    }
}

}  // namespace
}  // namespace mapdiff::io
