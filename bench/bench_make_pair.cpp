// Writes the peer-comparison inputs: the synthetic room as reference and scan (one box removed,
// one added), each with about N points, as binary PLY (mapdiff, Open3D, CloudCompare) and binary
// PCD (PCL). A plain program; it sits under the bench_*.cpp glob only to share the build.
//
//   bench_make_pair OUTPUT_DIR [POINTS=1000000] [SEED=1]

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "bench_scene.hpp"
#include "mapdiff/io/cloud_io.hpp"

int main(int argc, char** argv) {
    using namespace mapdiff;
    if (argc < 2 || argc > 4) {
        std::fprintf(stderr, "usage: %s OUTPUT_DIR [POINTS] [SEED]\n", argv[0]);
        return 2;
    }
    const std::filesystem::path dir = argv[1];
    const std::size_t points = argc > 2 ? std::stoul(argv[2]) : 1'000'000;
    const auto seed = static_cast<std::uint32_t>(argc > 3 ? std::stoul(argv[3]) : 1);
    std::filesystem::create_directories(dir);
    const sim::DemoScene scene = bench::make_scene(points, seed);
    for (const auto& [name, cloud] :
         {std::pair{"reference", &scene.reference}, std::pair{"scan", &scene.scan}}) {
        for (const char* ext : {".ply", ".pcd"}) {
            const auto path = dir / (std::string(name) + ext);
            if (auto written = io::write_cloud(path, *cloud); !written) {
                std::fprintf(stderr, "bench_make_pair: %s\n", written.error().message.c_str());
                return 1;
            }
        }
        std::printf("%s: %zu points\n", name, cloud->size());
    }
    return 0;
}
