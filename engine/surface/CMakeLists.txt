# Surface meshes of frames (usph surface, output.surface) and the formats viewers read (usph
# export: ParaView .pvd/.vtp, OpenVDB points): OpenVDB does the level sets, meshing and point
# grids. Apart from the simulation core: it reads frames through the engine's PLY reader only.
#
# Debian's libopenvdb-dev ships a FindOpenVDB module that also replaces find_package(TBB) with
# its own and requires Boost.Iostreams' headers; the shared library needs neither from us, so
# the header folder, the library and Imath (whose half type OpenVDB's headers include) suffice.
find_path(OPENVDB_INCLUDE_DIR openvdb/openvdb.h REQUIRED)
find_library(OPENVDB_LIBRARY openvdb REQUIRED)
find_package(Imath CONFIG REQUIRED)
add_library(usph_surface STATIC surface.cpp mesh_files.cpp surface_folder.cpp vtk_files.cpp vdb_points.cpp export_folder.cpp)
target_include_directories(usph_surface PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(usph_surface SYSTEM PRIVATE ${OPENVDB_INCLUDE_DIR})
target_link_libraries(usph_surface PUBLIC usph_engine PRIVATE ${OPENVDB_LIBRARY} Imath::Imath)
