#include "mapdiff/sim/scenario_plan.hpp"

namespace mapdiff::sim::detail {

namespace {

Eigen::Isometry3f placed(const Eigen::Vector2f& at, float yaw_rad, float z) {
    Eigen::Isometry3f p = Eigen::Isometry3f::Identity();
    p.linear() = Eigen::AngleAxisf(yaw_rad, Eigen::Vector3f::UnitZ()).toRotationMatrix();
    p.translation() = Eigen::Vector3f(at.x(), at.y(), z);
    return p;
}

// A box of `size` whose bottom centre is at `offset` in the placed frame.
TriangleMesh part(const Eigen::Isometry3f& frame,
                  const Eigen::Vector3f& offset,
                  const Eigen::Vector3f& size) {
    return box_mesh(size,
                    frame * Eigen::Translation3f(offset + Eigen::Vector3f(0, 0, 0.5f * size.z())));
}

}  // namespace

TriangleMesh room_shell(float l, float w, float h) {
    TriangleMesh m;
    m.append(quad_mesh({0, 0, 0}, {l, 0, 0}, {0, w, 0}));
    m.append(quad_mesh({0, 0, h}, {0, w, 0}, {l, 0, 0}));
    m.append(quad_mesh({0, 0, 0}, {0, 0, h}, {l, 0, 0}));
    m.append(quad_mesh({0, w, 0}, {l, 0, 0}, {0, 0, h}));
    m.append(quad_mesh({0, 0, 0}, {0, w, 0}, {0, 0, h}));
    m.append(quad_mesh({l, 0, 0}, {0, 0, h}, {0, w, 0}));
    return m;
}

TriangleMesh table_mesh(const Eigen::Vector2f& at, float yaw, const Eigen::Vector3f& s) {
    const Eigen::Isometry3f f = placed(at, yaw, 0);
    TriangleMesh m = part(f, {0, 0, s.z() - 0.03f}, {s.x(), s.y(), 0.03f});
    for (float sx : {-1.0f, 1.0f})
        for (float sy : {-1.0f, 1.0f})
            m.append(part(f, {sx * (0.5f * s.x() - 0.05f), sy * (0.5f * s.y() - 0.05f), 0},
                          {0.05f, 0.05f, s.z() - 0.03f}));
    return m;
}

TriangleMesh chair_mesh(const Eigen::Vector2f& at, float yaw) {
    const Eigen::Isometry3f f = placed(at, yaw, 0);
    TriangleMesh m = part(f, {0, 0, 0.44f}, {0.45f, 0.45f, 0.04f});
    m.append(part(f, {-0.2f, 0, 0.48f}, {0.03f, 0.45f, 0.45f}));
    for (float sx : {-1.0f, 1.0f})
        for (float sy : {-1.0f, 1.0f})
            m.append(part(f, {sx * 0.19f, sy * 0.19f, 0}, {0.03f, 0.03f, 0.44f}));
    return m;
}

TriangleMesh shelf_mesh(const Eigen::Vector2f& at,
                        float yaw,
                        const Eigen::Vector3f& s,
                        int shelves) {
    const Eigen::Isometry3f f = placed(at, yaw, 0);
    TriangleMesh m;
    for (float side : {-1.0f, 1.0f})
        m.append(part(f, {0, side * (0.5f * s.y() - 0.01f), 0}, {s.x(), 0.02f, s.z()}));
    m.append(part(f, {-0.5f * s.x() + 0.01f, 0, 0}, {0.02f, s.y(), s.z()}));
    for (int k = 0; k <= shelves; ++k) {
        const float z = (s.z() - 0.02f) * static_cast<float>(k) / static_cast<float>(shelves);
        m.append(part(f, {0, 0, z}, {s.x(), s.y(), 0.02f}));
        // Books or files on every shelf but the top: a row of boxes of varying height.
        if (k == shelves) continue;
        const float gap = s.z() / static_cast<float>(shelves);
        for (int b = 0; b < 4; ++b) {
            const float h = gap * (0.5f + 0.1f * static_cast<float>((k + b) % 4));
            m.append(part(f, {0, -0.35f * s.y() + 0.23f * s.y() * static_cast<float>(b), z + 0.02f},
                          {0.8f * s.x(), 0.18f * s.y(), h}));
        }
    }
    return m;
}

TriangleMesh pillar_mesh(const Eigen::Vector2f& at, float side, float height) {
    return part(placed(at, 0, 0), Eigen::Vector3f::Zero(), {side, side, height});
}

TriangleMesh tree_trunk_mesh(const Eigen::Vector2f& at, float radius, float height) {
    return cylinder_mesh({at.x(), at.y(), 0}, {0, 0, height}, radius, 24, false);
}

TriangleMesh car_mesh(const Eigen::Vector2f& at, float yaw) {
    // A compact car: body, cabin, four wheels (4.2 x 1.8 x 1.5 m).
    const Eigen::Isometry3f f = placed(at, yaw, 0);
    TriangleMesh m = part(f, {0, 0, 0.3f}, {4.2f, 1.8f, 0.6f});
    m.append(part(f, {-0.2f, 0, 0.9f}, {2.2f, 1.6f, 0.6f}));
    for (float sx : {-1.3f, 1.3f})
        for (float sy : {-0.8f, 0.8f})
            m.append(cylinder_mesh(f * Eigen::Vector3f(sx, sy - 0.1f, 0.32f),
                                   f.linear() * Eigen::Vector3f(0, 0.2f, 0), 0.32f, 20, true));
    return m;
}

Body box_object(std::int32_t id, const Eigen::Vector3f& c, float yaw, const Eigen::Vector3f& s) {
    Body b;
    b.object_id = id;
    b.mesh = part(placed(c.head<2>(), yaw, c.z()), Eigen::Vector3f::Zero(), s);
    return b;
}

}  // namespace mapdiff::sim::detail
