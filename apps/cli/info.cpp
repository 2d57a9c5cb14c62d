// mapdiff info FILE: format, count, fields, bounds.

#include <limits>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/io/cloud_io.hpp"

namespace mapdiff::cli {

namespace {

struct InfoOptions {
    std::vector<std::string> files;
    bool json = false;
};

nlohmann::json describe_cloud(const std::string& path, const PointCloud& cloud) {
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    for (std::size_t i = 0; i < cloud.size(); ++i)
        if (is_finite(cloud.points[i])) {
            lo = lo.cwiseMin(cloud.world(i));
            hi = hi.cwiseMax(cloud.world(i));
        }
    static const char* kFormats[] = {"pcd", "ply", "las", "laz", "text", "kitti-bin", "unknown"};
    nlohmann::json j;
    j["file"] = path;
    j["format"] = kFormats[static_cast<int>(io::format_from_path(path))];
    j["points"] = cloud.size();
    j["nonfinite_points"] = count_nonfinite(cloud);
    if (cloud.organized()) j["organized"] = {cloud.width, cloud.height};
    j["origin"] = {cloud.origin.x(), cloud.origin.y(), cloud.origin.z()};
    if (count_nonfinite(cloud) < cloud.size()) {
        j["bounds_min"] = {lo.x(), lo.y(), lo.z()};
        j["bounds_max"] = {hi.x(), hi.y(), hi.z()};
    }
    nlohmann::json fields = nlohmann::json::array();
    for (const Field& f : cloud.fields)
        fields.push_back({{"name", f.name}, {"type", std::string(scalar_name(f.type))}});
    j["fields"] = fields;
    if (cloud.sensor_pose) {
        const Eigen::Quaterniond q(cloud.sensor_pose->linear());
        const Eigen::Vector3d t = cloud.sensor_pose->translation();
        j["sensor_pose"] = {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()};
    }
    nlohmann::json meta = nlohmann::json::object();
    for (const auto& [k, v] : cloud.metadata) meta[k] = v;
    j["metadata"] = meta;
    return j;
}

void print_text(const nlohmann::json& j) {
    std::printf("%s: %s, %zu points", j["file"].get<std::string>().c_str(),
                j["format"].get<std::string>().c_str(), j["points"].get<std::size_t>());
    if (j.contains("organized"))
        std::printf(" (organized %ux%u)", j["organized"][0].get<unsigned>(),
                    j["organized"][1].get<unsigned>());
    std::printf(", %zu non-finite\n", j["nonfinite_points"].get<std::size_t>());
    std::printf("  fields:");
    for (const auto& f : j["fields"])
        std::printf(" %s:%s", f["name"].get<std::string>().c_str(),
                    f["type"].get<std::string>().c_str());
    std::printf("\n");
    if (j.contains("bounds_min"))
        std::printf("  bounds: [%.3f %.3f %.3f] .. [%.3f %.3f %.3f]\n",
                    j["bounds_min"][0].get<double>(), j["bounds_min"][1].get<double>(),
                    j["bounds_min"][2].get<double>(), j["bounds_max"][0].get<double>(),
                    j["bounds_max"][1].get<double>(), j["bounds_max"][2].get<double>());
    std::printf("  origin: %.3f %.3f %.3f\n", j["origin"][0].get<double>(),
                j["origin"][1].get<double>(), j["origin"][2].get<double>());
    if (j.contains("sensor_pose"))
        std::printf("  sensor pose: %s\n", j["sensor_pose"].dump().c_str());
}

int run_info(const InfoOptions& o) {
    nlohmann::json all = nlohmann::json::array();
    for (const auto& path : o.files) {
        const nlohmann::json j = describe_cloud(path, load_cloud(path));
        if (o.json)
            all.push_back(j);
        else
            print_text(j);
    }
    if (o.json) std::printf("%s\n", (all.size() == 1 ? all[0] : all).dump(2).c_str());
    return 0;
}

}  // namespace

std::function<int()> add_info(CLI::App& app) {
    auto o = std::make_shared<InfoOptions>();
    CLI::App* cmd = app.add_subcommand("info", "format, point count, fields and bounds of clouds");
    cmd->add_option("files", o->files, "point cloud files")->required();
    cmd->add_flag("--json", o->json, "print JSON");
    return [o] { return run_info(*o); };
}

}  // namespace mapdiff::cli
