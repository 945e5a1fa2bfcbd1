# ViSP's three-point servo for benchmarks/free_camera.py, which builds it out of the tree:
#   cmake -S benchmarks/visp -B BUILD_DIR -DCMAKE_BUILD_TYPE=Release && cmake --build BUILD_DIR
cmake_minimum_required(VERSION 3.10)
project(visp_three_points CXX)
find_package(VISP REQUIRED visp_core visp_robot visp_visual_features visp_vs)
add_executable(three_points three_points.cpp)
target_include_directories(three_points PRIVATE ${VISP_INCLUDE_DIRS})
target_link_libraries(three_points ${VISP_LIBRARIES})
