# render: the OSMesa depth camera (DESIGN.md: render -> assets -> core).
# OSMesa comes first on the link line and OpenGL::GL / -lGL never appears
# (native-stack.md section 10.6: gl* calls would bind to glvnd's libGL and do nothing).
if(NOT OSMESA_FOUND OR NOT OpenCV_FOUND)
  message(WARNING "render: OSMesa or OpenCV not found; iwm_render is not built")
  return()
endif()
set(render_deps iwm_core Eigen3::Eigen)
if(TARGET iwm_assets)
  list(PREPEND render_deps iwm_assets)
endif()
iwm_add_library(render
  SOURCES camera.cpp camera_spec.cpp decimate.cpp demo_scene.cpp gl_context.cpp image_io.cpp noise.cpp primitives.cpp
          recorder.cpp
  DEPS ${render_deps}
  PRIVATE_DEPS PkgConfig::OSMESA ${OpenCV_LIBS})
