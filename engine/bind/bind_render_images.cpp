// Lua module iwm.render, part 3: depth images, their PNG writers, contact sheets and the
// episode recorder. Exports:
//   iwm.render.image(width, height [, values])  a DepthImage (values: table, row-major)
//   iwm.render.save_depth_png(img, path)         16-bit PNG, 0.1 mm units, 0 = invalid
//   iwm.render.load_depth_png(path)              -> DepthImage
//   iwm.render.save_color_png(img, path [, {min=, max=, shade=, camera=, scale=}])
//                                    8-bit colour-mapped PNG (Turbo, near red, invalid black);
//                                    shade = true draws shaded surfaces (needs camera=)
//   iwm.render.save_grid{images=, path=, labels=, cols=, cell=, title=, camera=, shade=, min=,
//                        max=, scale=}  a contact sheet: the images in a labelled grid,
//                                    shaded when camera= is given (unless shade = false)
//   iwm.render.recorder{path=, fps=, scale=, min=, max=, shade=, quality=, camera=,
//                       external_camera=}
//                                    an MJPG/AVI episode Recorder (colour-mapped depth; shaded
//                                    with camera=; the external view beside it when given)
//   img:width(), img:height()        the image size in pixels (#img: width * height)
//   img:at(row, col)                 one depth in metres (1-based)
//   img:stats()                      {valid=, min=, max=, mean=} over the valid pixels
//   img:to_table(), img:bytes()      row-major depths as a table, or raw float32 little-endian
//   rec:add(img [, external_img])    appends one frame
//   rec:frames()                     frames written so far
//   rec:close()                      finishes the file -> frame count
#include <algorithm>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "bind/bind_render_internal.h"
#include "bind/runtime.h"
#include "core/error.h"
#include "render/image_io.h"
#include "render/recorder.h"

namespace iwm::bind::render_bind {

using render::DepthImage;

DepthImage& CheckImage(lua_State* L, int idx, const char* fname) {
  return *CheckShared<DepthImage>(L, idx, kImage, fname);
}

void PushImage(lua_State* L, DepthImage img) {
  PushShared<DepthImage>(L, std::make_shared<DepthImage>(std::move(img)), kImage);
}

namespace {

using render::DepthCamera;

// ---------------------------------------------------------------- images

IWM_LUA_FN(l_image) {
  const char* fn = "iwm.render.image";
  CheckArgCount(L, 2, 3, fn);
  const int64_t w = CheckInteger(L, 1, fn, "width"), h = CheckInteger(L, 2, fn, "height");
  IWM_CHECK(w >= 1 && w <= 4096 && h >= 1 && h <= 4096, fn,
            ": width and height must be in 1..4096 (got ", w, "x", h, ")");
  DepthImage img(static_cast<int>(w), static_cast<int>(h), 0.0f);
  if (!lua_isnoneornil(L, 3)) {
    const std::vector<double> v = CheckNumberArray(L, 3, fn, "values");
    IWM_CHECK(v.size() == img.size(), fn, ": values has ", v.size(), " numbers (expected ", w, "x",
              h, " = ", img.size(), ")");
    for (size_t i = 0; i < v.size(); ++i) img.data[i] = static_cast<float>(v[i]);
  }
  PushImage(L, std::move(img));
  return 1;
}

IWM_LUA_FN(l_img_width) {
  lua_pushinteger(L, CheckImage(L, 1, "iwm.render.DepthImage:width").width);
  return 1;
}
IWM_LUA_FN(l_img_height) {
  lua_pushinteger(L, CheckImage(L, 1, "iwm.render.DepthImage:height").height);
  return 1;
}
IWM_LUA_FN(l_img_len) {
  lua_pushinteger(L, static_cast<lua_Integer>(CheckImage(L, 1, "#DepthImage").size()));
  return 1;
}
IWM_LUA_FN(l_img_at) {
  const char* fn = "iwm.render.DepthImage:at";
  CheckArgCount(L, 3, 3, fn);
  const DepthImage& img = CheckImage(L, 1, fn);
  const int64_t r = CheckInteger(L, 2, fn, "row"), c = CheckInteger(L, 3, fn, "col");
  IWM_CHECK(r >= 1 && r <= img.height && c >= 1 && c <= img.width, fn, ": pixel (", r, ", ", c,
            ") is outside the ", img.width, "x", img.height, " image (rows 1..", img.height,
            ", cols 1..", img.width, ")");
  lua_pushnumber(L, img.at(static_cast<int>(r - 1), static_cast<int>(c - 1)));
  return 1;
}
IWM_LUA_FN(l_img_stats) {
  const render::DepthStats s =
      render::ComputeStats(CheckImage(L, 1, "iwm.render.DepthImage:stats"));
  lua_createtable(L, 0, 4);
  lua_pushinteger(L, static_cast<lua_Integer>(s.valid));
  lua_setfield(L, -2, "valid");
  lua_pushnumber(L, s.min);
  lua_setfield(L, -2, "min");
  lua_pushnumber(L, s.max);
  lua_setfield(L, -2, "max");
  lua_pushnumber(L, s.mean);
  lua_setfield(L, -2, "mean");
  return 1;
}
IWM_LUA_FN(l_img_to_table) {
  const DepthImage& img = CheckImage(L, 1, "iwm.render.DepthImage:to_table");
  PushNumberArray(L, img.data.data(), img.data.size());
  return 1;
}
IWM_LUA_FN(l_img_bytes) {
  const DepthImage& img = CheckImage(L, 1, "iwm.render.DepthImage:bytes");
  lua_pushlstring(L, reinterpret_cast<const char*>(img.data.data()),
                  img.data.size() * sizeof(float));
  return 1;
}
int ImageToString(lua_State* L) {
  auto* box = static_cast<Box<DepthImage>*>(luaL_testudata(L, 1, kImage));
  if (!box || !box->ptr) {
    lua_pushstring(L, "DepthImage (closed)");
  } else {
    const render::DepthStats s = render::ComputeStats(*box->ptr);
    lua_pushfstring(L, "DepthImage(%dx%d, %d valid, %f..%f m)", box->ptr->width, box->ptr->height,
                    static_cast<int>(s.valid), s.min, s.max);
  }
  return 1;
}

IWM_LUA_FN(l_save_depth_png) {
  const char* fn = "iwm.render.save_depth_png";
  CheckArgCount(L, 2, 2, fn);
  render::SaveDepthPng16(CheckImage(L, 1, fn), CheckString(L, 2, fn, "path"));
  return 0;
}

IWM_LUA_FN(l_load_depth_png) {
  const char* fn = "iwm.render.load_depth_png";
  CheckArgCount(L, 1, 1, fn);
  PushImage(L, render::LoadDepthPng16(CheckString(L, 1, fn, "path")));
  return 1;
}

// Colour view of an image from options {min=, max=, shade=, camera=, scale=}.
struct ViewOptions {
  double min = 0, max = 0;
  bool shade = false;
  const DepthCamera* camera = nullptr;
  int scale = 1;
};

void ReadView(lua_State* L, Options& o, const char* fn, ViewOptions* v) {
  if (auto x = o.Number("min")) v->min = *x;
  if (auto x = o.Number("max")) v->max = *x;
  if (auto x = o.Boolean("shade")) v->shade = *x;
  if (auto x = o.Integer("scale")) v->scale = static_cast<int>(*x);
  o.PushRaw("camera");
  if (!lua_isnil(L, -1)) v->camera = &*CheckShared<DepthCamera>(L, lua_gettop(L), kCamera, fn);
  lua_pop(L, 1);  // the camera stays alive: the options table holds it
  IWM_CHECK(!v->shade || v->camera, fn, ": shade = true needs camera = (for its intrinsics)");
}

render::Image8 View(const DepthImage& img, const ViewOptions& v) {
  render::Image8 out;
  if (v.shade) {
    const auto& k = v.camera->config().intrinsics;
    IWM_CHECK(k.width == img.width && k.height == img.height, "iwm.render: image is ", img.width,
              "x", img.height, " but the camera is ", k.width, "x", k.height);
    out = render::ShadeDepth(img, k);
  } else {
    out = render::ColorizeDepth(img, v.min, v.max);
  }
  return render::Upscale(out, v.scale);
}

const OptionKeys kColorPngKeys{"iwm.render.save_color_png",
                               {"min", "max", "shade", "camera", "scale"}};
IWM_LUA_FN(l_save_color_png) {
  const char* fn = "iwm.render.save_color_png";
  CheckArgCount(L, 2, 3, fn);
  const DepthImage& img = CheckImage(L, 1, fn);
  const std::string path = CheckString(L, 2, fn, "path");
  Options o(L, 3, fn, kColorPngKeys, true);
  ViewOptions v;
  ReadView(L, o, fn, &v);
  o.Finish();
  render::SavePng(View(img, v), path);
  return 0;
}

const OptionKeys kGridKeys{"iwm.render.save_grid",
                           {"images", "path", "labels", "cols", "cell", "title", "shade", "scale",
                            "camera", "min", "max"}};
IWM_LUA_FN(l_save_grid) {
  const char* fn = "iwm.render.save_grid";
  CheckArgCount(L, 1, 1, fn);
  Options o(L, 1, fn, kGridKeys);
  const std::string path = *o.String("path", true);
  const int cols = static_cast<int>(o.Integer("cols").value_or(10));
  const int cell = static_cast<int>(o.Integer("cell").value_or(160));
  const std::string title = o.String("title").value_or("");
  ViewOptions v;
  const bool shade_given = o.Has("shade");
  ReadView(L, o, fn, &v);
  if (!shade_given) v.shade = v.camera != nullptr;  // shaded when a camera is given
  std::vector<render::Image8> images;
  o.PushRaw("images");
  IWM_CHECK(lua_istable(L, -1), fn, ": images must be a list of DepthImage (got ", TypeName(L, -1),
            ")");
  const int n = static_cast<int>(luaL_len(L, -1));
  for (int i = 1; i <= n; ++i) {
    lua_rawgeti(L, -1, i);
    images.push_back(View(CheckImage(L, lua_gettop(L), fn), v));
    lua_pop(L, 1);
  }
  lua_pop(L, 1);
  std::vector<std::string> labels;
  o.PushRaw("labels");
  if (!lua_isnil(L, -1)) {
    IWM_CHECK(lua_istable(L, -1), fn, ": labels must be a list of strings");
    const int m = static_cast<int>(luaL_len(L, -1));
    for (int i = 1; i <= m; ++i) {
      lua_rawgeti(L, -1, i);
      labels.push_back(luaL_tolstring(L, -1, nullptr));
      lua_pop(L, 2);
    }
  }
  lua_pop(L, 1);
  o.Finish();
  const int cell_h = images.empty() ? cell : cell * images[0].height / std::max(1, images[0].width);
  render::SavePng(render::ComposeGrid(images, labels, cols, cell, std::max(8, cell_h), title),
                  path);
  return 0;
}

// ---------------------------------------------------------------- recorder

struct LuaRecorder {
  std::unique_ptr<render::VideoRecorder> rec;
  ViewOptions depth_view, external_view;
  std::shared_ptr<DepthCamera> camera_keep, external_keep;  // keep shade cameras alive
};

const OptionKeys kRecorderKeys{
    "iwm.render.recorder",
    {"path", "fps", "scale", "min", "max", "shade", "quality", "camera", "external_camera"}};
IWM_LUA_FN(l_recorder) {
  const char* fn = "iwm.render.recorder";
  CheckArgCount(L, 1, 1, fn);
  Options o(L, 1, fn, kRecorderKeys);
  auto r = std::make_shared<LuaRecorder>();
  const std::string path = *o.String("path", true);
  const double fps = o.Number("fps").value_or(60.0);
  const int quality = static_cast<int>(o.Integer("quality").value_or(90));
  ReadView(L, o, fn, &r->depth_view);
  if (r->depth_view.scale == 1 && !o.Has("scale")) r->depth_view.scale = 3;
  o.PushRaw("camera");
  if (!lua_isnil(L, -1)) r->camera_keep = CheckShared<DepthCamera>(L, lua_gettop(L), kCamera, fn);
  lua_pop(L, 1);
  o.PushRaw("external_camera");
  if (!lua_isnil(L, -1)) {
    r->external_keep = CheckShared<DepthCamera>(L, lua_gettop(L), kCamera, fn);
    r->external_view.camera = r->external_keep.get();
    r->external_view.shade = true;
  }
  lua_pop(L, 1);
  o.Finish();
  r->depth_view.camera = r->camera_keep.get();
  r->rec = std::make_unique<render::VideoRecorder>(path, fps, quality);
  PushShared<LuaRecorder>(L, r, kRecorder);
  return 1;
}

IWM_LUA_FN(l_rec_add) {
  const char* fn = "iwm.render.Recorder:add";
  CheckArgCount(L, 2, 3, fn);
  LuaRecorder& r = *CheckShared<LuaRecorder>(L, 1, kRecorder, fn);
  render::Image8 frame = View(CheckImage(L, 2, fn), r.depth_view);
  if (!lua_isnoneornil(L, 3)) {
    const DepthImage& ext = CheckImage(L, 3, fn);
    ViewOptions v = r.external_view;
    if (v.shade && (v.camera->width() != ext.width || v.camera->height() != ext.height))
      v.shade = false;
    frame = render::HStack(frame, View(ext, v));
  }
  r.rec->Add(frame);
  return 0;
}

IWM_LUA_FN(l_rec_frames) {
  lua_pushinteger(
      L, CheckShared<LuaRecorder>(L, 1, kRecorder, "iwm.render.Recorder:frames")->rec->frames());
  return 1;
}

IWM_LUA_FN(l_rec_close) {
  auto* box = static_cast<Box<LuaRecorder>*>(luaL_checkudata(L, 1, kRecorder));
  if (!box->ptr) return 0;
  const int n = box->ptr->rec->Close();
  box->ptr.reset();
  lua_pushinteger(L, n);
  return 1;
}

const luaL_Reg kImageMethods[] = {
    {"width", l_img_width}, {"height", l_img_height},     {"at", l_img_at},
    {"stats", l_img_stats}, {"to_table", l_img_to_table}, {"bytes", l_img_bytes},
    {nullptr, nullptr}};
const luaL_Reg kImageMeta[] = {{"__len", l_img_len}, {nullptr, nullptr}};
const luaL_Reg kRecorderMethods[] = {
    {"add", l_rec_add}, {"frames", l_rec_frames}, {nullptr, nullptr}};
const luaL_Reg kRecorderMeta[] = {{"__close", l_rec_close}, {nullptr, nullptr}};
const luaL_Reg kImageFns[] = {{"image", l_image},
                              {"save_depth_png", l_save_depth_png},
                              {"load_depth_png", l_load_depth_png},
                              {"save_color_png", l_save_color_png},
                              {"save_grid", l_save_grid},
                              {"recorder", l_recorder},
                              {nullptr, nullptr}};

}  // namespace

void OpenRenderImages(lua_State* L, int module_idx) {
  RegisterType<DepthImage>(L, {kImage, "DepthImage", kImageMethods, kImageMeta}, ImageToString);
  RegisterType<LuaRecorder>(L, {kRecorder, "Recorder", kRecorderMethods, kRecorderMeta});
  // The recorder's close() must finish the file and return the frame count.
  luaL_getmetatable(L, kRecorder);
  lua_getfield(L, -1, "__index");
  lua_pushcfunction(L, l_rec_close);
  lua_setfield(L, -2, "close");
  lua_pop(L, 2);
  lua_pushvalue(L, module_idx);
  SetFunctions(L, kImageFns);
  lua_pop(L, 1);
}

}  // namespace iwm::bind::render_bind
