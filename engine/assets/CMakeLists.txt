# assets: meshes, signed distance fields, assemblies, loaders and the procedural generator.
# Depends on core, assimp (mesh files) and urdfdom (AutoMate URDFs) only (DESIGN.md).
set(assets_sources mesh_io.cpp ply_reader.cpp mesh_props.cpp mesh_query.cpp mesh_query_lanes.cpp mesh_validate.cpp sampling.cpp sdf.cpp sdf_query.cpp sdf_query_batch.cpp sdf_build_block.cpp sdf_build_sample.cpp sdf_build_lanes.cpp sdf_io.cpp sdf_check.cpp)
foreach(f assembly.cpp assembly_io.cpp automate.cpp yaml_lite.cpp polygon.cpp generator.cpp)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${f})
    list(APPEND assets_sources ${f})
  endif()
endforeach()
iwm_add_library(assets SOURCES ${assets_sources} DEPS iwm_core PRIVATE_DEPS assimp::assimp urdfdom::urdfdom_model)
# Generated geometry must be the same bytes on every machine: no fused multiply-add
# contraction (its rounding differs between -march levels) in the files that make it.
set_source_files_properties(polygon.cpp generator.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
# Vectorized std::sqrt (the list rule's bounds, winding numbers): no errno to set.
set_source_files_properties(sdf_build_block.cpp sdf_build_sample.cpp sdf_build_lanes.cpp mesh_query_lanes.cpp PROPERTIES COMPILE_OPTIONS -fno-math-errno)
