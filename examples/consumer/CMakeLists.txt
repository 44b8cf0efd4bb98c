# A downstream project using the installed library:
#   cmake -S examples/consumer -B build-consumer -DCMAKE_PREFIX_PATH=<install prefix>
cmake_minimum_required(VERSION 3.22)
project(dlf_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(deeplidarflow REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE dlf::dlf)
