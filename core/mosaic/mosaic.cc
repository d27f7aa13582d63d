#include "core/mosaic/mosaic.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <system_error>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <vips/vips.h>

#include "core/io/atomic_file.h"
#include "core/io/json_file.h"
#include "core/mosaic/page.h"
#include "core/mosaic/render.h"

namespace combwatch {
namespace fs = std::filesystem;

namespace {

constexpr const char* kStagingDir = ".mosaic.partial";
constexpr const char* kViewerDirName = "openseadragon";

// libvips wants one initialisation per process before any use; it is the one
// piece of process state core touches, done once and thread-safely here.
Status InitVips() {
  static std::once_flag once;
  static std::string failure;
  std::call_once(once, [] {
    if (VIPS_INIT("combwatch") != 0) failure = "libvips failed to initialise";
  });
  if (!failure.empty()) return Error{"mosaic: " + failure};
  return Status::Ok();
}

// libvips's accumulated error text as one line (and clears it).
std::string VipsErrorText() {
  char* text = vips_error_buffer_copy();
  std::string s = text ? text : "";
  g_free(text);
  for (char& c : s)
    if (c == '\n') c = ' ';
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s.empty() ? "unknown libvips error" : s;
}

struct VipsUnref {
  void operator()(VipsImage* image) const { g_object_unref(image); }
};
using VipsImagePtr = std::unique_ptr<VipsImage, VipsUnref>;

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

bool ValidLayerName(const std::string& name) {
  if (name.empty() || name.size() > 64) return false;
  for (const char c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-')) return false;
  return true;
}

Status CheckLayers(const Scan& scan, const std::vector<MosaicLayer>& layers) {
  if (layers.empty()) return Error{"mosaic: no layer to render"};
  std::set<std::string> names;
  for (const auto& layer : layers) {
    if (!ValidLayerName(layer.name))
      return Error{"mosaic: layer name '" + layer.name + "' must be 1-64 letters, digits, '_' or '-'"};
    if (!names.insert(layer.name).second) return Error{"mosaic: layer name '" + layer.name + "' used twice"};
    if (layer.poses.size() != scan.frames.size())
      return Error{"mosaic: layer '" + layer.name + "' has " + std::to_string(layer.poses.size()) + " poses for " +
                   std::to_string(scan.frames.size()) + " frames"};
  }
  return Status::Ok();
}

bool SamePoses(const std::vector<std::optional<Affine2>>& a, const std::vector<std::optional<Affine2>>& b) {
  if (a.size() != b.size()) return false;
  for (size_t k = 0; k < a.size(); ++k)
    if (a[k].has_value() != b[k].has_value() || (a[k] && a[k]->ToArray() != b[k]->ToArray())) return false;
  return true;
}

// Two layers that draw the same frames at the same poses in the same grey levels.
bool SameDrawing(const MosaicLayer& a, const MosaicLayer& b) {
  if (a.photometry != b.photometry || a.more.size() != b.more.size() || !SamePoses(a.poses, b.poses)) return false;
  for (size_t p = 0; p < a.more.size(); ++p)
    if (a.more[p].scan != b.more[p].scan || a.more[p].photometry != b.more[p].photometry ||
        !SamePoses(a.more[p].poses, b.more[p].poses))
      return false;
  return true;
}

// Renders one layer into a raw 8-bit file, band by band; with `views_raw`,
// a beefree layer also writes its views layer there in the same pass.
Result<LayerRender> RenderToRaw(const Scan& scan, const MosaicLayer& layer, const MosaicCanvas& canvas,
                                const MosaicOptions& options, const fs::path& raw,
                                const std::function<void()>& on_draw, const fs::path& views_raw = {}) {
  std::unique_ptr<std::FILE, FileCloser> file(std::fopen(raw.c_str(), "wb"));
  if (!file) return Error::At(raw.string(), 0, std::string("cannot create: ") + std::strerror(errno));
  std::unique_ptr<std::FILE, FileCloser> views;
  if (!views_raw.empty()) {
    views.reset(std::fopen(views_raw.c_str(), "wb"));
    if (!views) return Error::At(views_raw.string(), 0, std::string("cannot create: ") + std::strerror(errno));
  }
  auto writer = [](std::FILE* f, const fs::path& path) {
    return [f, path](int, const cv::Mat& band) -> Status {
      for (int r = 0; r < band.rows; ++r) {
        if (std::fwrite(band.ptr(r), 1, size_t(band.cols), f) != size_t(band.cols))
          return Error::At(path.string(), 0, std::string("write failed: ") + std::strerror(errno));
      }
      return Status::Ok();
    };
  };
  auto render = RenderLayer(scan, layer, canvas, options, writer(file.get(), raw), on_draw,
                            views ? BandSink(writer(views.get(), views_raw)) : BandSink());
  if (render.ok() && views && (std::fflush(views.get()) != 0 || std::ferror(views.get())))
    return Error::At(views_raw.string(), 0, std::string("write failed: ") + std::strerror(errno));
  if (!render.ok()) return render;
  if (std::fflush(file.get()) != 0 || std::ferror(file.get()))
    return Error::At(raw.string(), 0, std::string("write failed: ") + std::strerror(errno));
  return render;
}

// Deep Zoom pyramid `<stem>.dzi` + `<stem>_files/` of a raw canvas, and the preview.
Status TileRaw(const fs::path& raw, const MosaicCanvas& canvas, const MosaicOptions& options, const fs::path& stem,
               const fs::path* preview) {
  VipsImage* loaded = nullptr;
  if (vips_rawload(raw.c_str(), &loaded, canvas.width, canvas.height, 1, "format", VIPS_FORMAT_UCHAR,
                   "interpretation", VIPS_INTERPRETATION_B_W, nullptr) != 0)
    return Error{"mosaic: reading " + raw.string() + ": " + VipsErrorText()};
  VipsImagePtr image(loaded);
  const std::string suffix = ".jpg[Q=" + std::to_string(options.tile_quality) + ",strip]";
  if (vips_dzsave(image.get(), stem.c_str(), "tile_size", options.tile_size, "overlap", options.tile_overlap,
                  "suffix", suffix.c_str(), nullptr) != 0)
    return Error{"mosaic: writing " + stem.string() + ".dzi: " + VipsErrorText()};
  if (preview) {
    VipsImage* small = nullptr;
    if (vips_thumbnail_image(image.get(), &small, options.preview_max_px, "height", VIPS_MAX_COORD, "size",
                             VIPS_SIZE_DOWN, nullptr) != 0)
      return Error{"mosaic: shrinking the preview: " + VipsErrorText()};
    VipsImagePtr thumbnail(small);
    if (vips_pngsave(thumbnail.get(), preview->c_str(), "compression", 6, nullptr) != 0)
      return Error{"mosaic: writing " + preview->string() + ": " + VipsErrorText()};
    // Preview pixel p covers canvas pixels [p f, (p + 1) f): its centre is
    // canvas pixel (p + 0.5) f - 0.5, world origin + that / scale.
    const int pw = vips_image_get_width(thumbnail.get()), ph = vips_image_get_height(thumbnail.get());
    const double fx = double(canvas.width) / pw, fy = double(canvas.height) / ph;
    const nlohmann::json placement = {
        {"format", "combwatch-preview/1"},
        {"layer", stem.filename().string()},
        {"width", pw},
        {"height", ph},
        {"origin", {canvas.origin_x + (0.5 * fx - 0.5) / canvas.scale, canvas.origin_y + (0.5 * fy - 0.5) / canvas.scale}},
        {"pixel_size", {fx / canvas.scale, fy / canvas.scale}}};
    fs::path sidecar = *preview;
    sidecar.replace_extension(".json");
    if (Status st = WriteFileAtomically(sidecar, placement.dump(1) + "\n"); !st.ok()) return st;
  }
  return Status::Ok();
}

// Replaces out_dir/<name> by staging/<name>.
Status MoveIntoPlace(const fs::path& staging, const fs::path& out_dir, const std::string& name) {
  std::error_code ec;
  const fs::path target = out_dir / name;
  fs::remove_all(target, ec);
  if (ec) return Error::At(target.string(), 0, "cannot replace: " + ec.message());
  fs::rename(staging / name, target, ec);
  if (ec) return Error::At(target.string(), 0, "cannot move into place: " + ec.message());
  return Status::Ok();
}

}  // namespace

bool MosaicOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& what) {
    if (error) *error = what;
    return false;
  };
  if (!(scale > 0 && scale <= 1)) return fail("scale must be in (0, 1], got " + std::to_string(scale));
  if (tile_size < 16 || tile_size > 8192) return fail("tile_size must be in 16..8192, got " + std::to_string(tile_size));
  if (tile_overlap < 0 || tile_overlap > tile_size / 2)
    return fail("tile_overlap must be in 0..tile_size/2, got " + std::to_string(tile_overlap));
  if (tile_quality < 1 || tile_quality > 100)
    return fail("tile_quality must be in 1..100, got " + std::to_string(tile_quality));
  if (preview_max_px < 16) return fail("preview_max_px must be at least 16, got " + std::to_string(preview_max_px));
  if (band_height_px < 16) return fail("band_height_px must be at least 16, got " + std::to_string(band_height_px));
  if (background < 0 || background > 255) return fail("background must be in 0..255, got " + std::to_string(background));
  if (threads < 1 || threads > 256) return fail("threads must be in 1..256, got " + std::to_string(threads));
  if (max_canvas_side_px < 1 || max_canvas_side_px > VIPS_MAX_COORD)
    return fail("max_canvas_side_px must be in 1.." + std::to_string(VIPS_MAX_COORD));
  if (max_canvas_pixels < 1) return fail("max_canvas_pixels must be positive");
  if (!(feather_share > 0 && feather_share <= 0.5))
    return fail("feather_share must be in (0, 0.5], got " + std::to_string(feather_share));
  if (composite_band_bytes < (1 << 20)) return fail("composite_band_bytes must be at least 1 MiB");
  if (write_page && viewer_dir.empty()) return fail("write_page needs viewer_dir (the OpenSeadragon build)");
  return true;
}

Result<std::optional<MosaicPreview>> ReadMosaicPreview(const fs::path& dir) {
  const fs::path png = dir / "preview.png", sidecar = dir / "preview.json";
  std::error_code ec;
  if (!fs::is_regular_file(png, ec) || !fs::is_regular_file(sidecar, ec)) return std::optional<MosaicPreview>();
  auto j = ReadJsonFile(sidecar);
  if (!j.ok()) return j.error();
  auto bad = [&](const std::string& what) { return Error{sidecar.string() + ": " + what}; };
  if (!j->is_object() || j->value("format", "") != "combwatch-preview/1") return bad("not a combwatch-preview/1 file");
  MosaicPreview p;
  p.png = png;
  try {
    p.layer = j->at("layer").get<std::string>();
    p.width = j->at("width").get<int>();
    p.height = j->at("height").get<int>();
    for (int k = 0; k < 2; ++k) {
      p.origin[k] = j->at("origin").at(k).get<double>();
      p.pixel_size[k] = j->at("pixel_size").at(k).get<double>();
    }
  } catch (const nlohmann::json::exception& e) {
    return bad(e.what());
  }
  if (p.width < 1 || p.height < 1) return bad("width and height must be positive");
  for (int k = 0; k < 2; ++k)
    if (!std::isfinite(p.origin[k]) || !std::isfinite(p.pixel_size[k]) || p.pixel_size[k] <= 0)
      return bad("origin and pixel_size must be finite, pixel_size positive");
  return std::optional<MosaicPreview>(std::move(p));
}

Result<MosaicReport> WriteMosaic(const Scan& scan, const std::vector<MosaicLayer>& layers,
                                 const MosaicOptions& options, const fs::path& out_dir,
                                 const MosaicProgress& progress) {
  const auto started = std::chrono::steady_clock::now();
  std::string why;
  if (!options.IsValid(&why)) return Error{"mosaic: " + why};
  if (Status st = CheckLayers(scan, layers); !st.ok()) return st.error();
  if (options.write_page && !fs::is_regular_file(options.viewer_dir / "openseadragon.min.js"))
    return Error::At(options.viewer_dir.string(), 0, "no openseadragon.min.js: not an OpenSeadragon build");
  if (Status st = InitVips(); !st.ok()) return st.error();
  auto canvas = PlanCanvas(scan, layers, options);
  if (!canvas.ok()) return canvas.error();

  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) return Error::At(out_dir.string(), 0, "cannot create: " + ec.message());
  const fs::path staging = out_dir / kStagingDir;
  fs::remove_all(staging, ec);  // left by an interrupted run
  fs::create_directory(staging, ec);
  if (ec) return Error::At(staging.string(), 0, "cannot create: " + ec.message());
  // The staging folder goes whatever happens below.
  struct RemoveStaging {
    fs::path dir;
    ~RemoveStaging() {
      std::error_code ignored;
      fs::remove_all(dir, ignored);
    }
  } remove_staging{staging};

  // A views layer of the same drawing as a beefree layer comes out of that
  // layer's pass (one reservoir, two outputs).
  std::vector<int> views_of(layers.size(), -1), partner(layers.size(), -1);
  for (size_t i = 0; i < layers.size(); ++i) {
    if (layers[i].blend != MosaicBlend::kViews) continue;
    for (size_t j = 0; j < layers.size(); ++j)
      if (layers[j].blend == MosaicBlend::kBeeFree && views_of[j] < 0 && SameDrawing(layers[i], layers[j])) {
        views_of[j] = int(i), partner[i] = int(j);
        break;
      }
  }
  size_t total = 0, done = 0;
  for (size_t i = 0; i < layers.size(); ++i)
    if (partner[i] < 0) total += CountLayerDraws(scan, layers[i], *canvas, options);
  const auto on_draw = [&] {
    ++done;
    if (progress) progress(done, total);
  };

  MosaicReport report;
  report.origin_x = canvas->origin_x;
  report.origin_y = canvas->origin_y;
  std::vector<std::string> outputs;
  std::set<std::string> reported;  // an unreadable frame is reported once, not once per layer
  std::vector<std::optional<LayerRender>> rendered(layers.size());
  for (size_t i = 0; i < layers.size(); ++i) {
    const MosaicLayer& layer = layers[i];
    const fs::path raw = staging / (layer.name + ".raw");
    if (!rendered[i]) {
      // The pass that draws this layer: its own, or its beefree partner's.
      const size_t drawn = partner[i] >= 0 ? size_t(partner[i]) : i;
      const int views = views_of[drawn];
      auto render = RenderToRaw(scan, layers[drawn], *canvas, options, staging / (layers[drawn].name + ".raw"),
                                on_draw, views >= 0 ? staging / (layers[size_t(views)].name + ".raw") : fs::path());
      if (!render.ok()) return render.error();
      if (views >= 0) rendered[size_t(views)] = *render;
      rendered[drawn] = std::move(*render);
    }
    LayerRender& render = *rendered[i];
    const fs::path preview = staging / "preview.png";
    if (Status st = TileRaw(raw, *canvas, options, staging / layer.name, i == 0 ? &preview : nullptr); !st.ok())
      return st.error();
    fs::remove(raw, ec);
    for (auto& issue : render.issues)
      if (reported.insert(issue.ToString()).second) report.issues.push_back(std::move(issue));
    report.layers.push_back({layer.name, canvas->width, canvas->height, render.frames_drawn});
    outputs.push_back(layer.name + ".dzi");
    outputs.push_back(layer.name + "_files");
  }
  outputs.push_back("preview.png");
  outputs.push_back("preview.json");

  if (options.write_page) {
    std::vector<PageLayer> page_layers;
    for (size_t i = 0; i < layers.size(); ++i)
      page_layers.push_back({layers[i].name, layers[i].label.empty() ? layers[i].name : layers[i].label,
                             report.layers[i].width, report.layers[i].height, report.layers[i].frames});
    PageOptions page;
    page.title = scan.meta.scan_id.empty() ? scan.dir.filename().string() : scan.meta.scan_id;
    page.tile_size = options.tile_size;
    page.tile_overlap = options.tile_overlap;
    page.scale = canvas->scale;
    page.origin_x = canvas->origin_x;
    page.origin_y = canvas->origin_y;
    const fs::path index = staging / "index.html";
    {
      std::unique_ptr<std::FILE, FileCloser> file(std::fopen(index.c_str(), "wb"));
      const std::string html = MosaicPageHtml(page, page_layers);
      if (!file || std::fwrite(html.data(), 1, html.size(), file.get()) != html.size() ||
          std::fflush(file.get()) != 0)
        return Error::At(index.string(), 0, std::string("cannot write: ") + std::strerror(errno));
    }
    fs::copy(options.viewer_dir, staging / kViewerDirName, fs::copy_options::recursive, ec);
    if (ec) return Error::At(options.viewer_dir.string(), 0, "cannot copy the viewer: " + ec.message());
    outputs.push_back(kViewerDirName);
    outputs.push_back("index.html");  // last: a page never points at tiles not in place yet
  }
  for (const auto& name : outputs)
    if (Status st = MoveIntoPlace(staging, out_dir, name); !st.ok()) return st.error();
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return report;
}

Result<std::vector<MosaicBlend>> ParseMosaicBlends(const std::string& list) {
  std::vector<MosaicBlend> out;
  std::string word;
  for (size_t i = 0; i <= list.size(); ++i) {
    if (i < list.size() && list[i] != ',') {
      word += list[i];
      continue;
    }
    MosaicBlend b;
    if (word.empty()) return Error{"'" + list + "' has an empty layer name (layers are separated by single commas)"};
    if (!ParseEnum(word, &b)) return Error{"mosaic layer '" + word + "' is not " + EnumNameList<MosaicBlend>()};
    if (std::find(out.begin(), out.end(), b) == out.end()) out.push_back(b);
    word.clear();
  }
  return out;
}

std::vector<std::optional<Affine2>> ThinPoses(const std::vector<std::optional<Affine2>>& poses, int width, int height,
                                              int views) {
  if (views <= 0) return poses;
  const double cu = 0.5 * (width - 1), cv = 0.5 * (height - 1);
  std::vector<std::optional<std::array<double, 2>>> centre(poses.size());
  for (size_t k = 0; k < poses.size(); ++k)
    if (poses[k]) {
      std::array<double, 2> c;
      poses[k]->Apply(cu, cv, &c[0], &c[1]);
      centre[k] = c;
    }
  // Far enough from `from` along the step between them: the frame's extent in
  // that direction over `views`.
  auto far = [&](const std::array<double, 2>& from, const std::array<double, 2>& to) {
    const double dx = to[0] - from[0], dy = to[1] - from[1], d = std::hypot(dx, dy);
    if (d == 0) return false;
    return d * views >= (width * std::abs(dx) + height * std::abs(dy)) / d;
  };
  std::vector<std::optional<Affine2>> out(poses.size());
  std::optional<std::array<double, 2>> last;
  for (size_t k = 0; k < poses.size(); ++k) {
    if (!centre[k]) continue;
    size_t next = k + 1;
    while (next < poses.size() && !centre[next]) ++next;
    const bool ends_run = next >= poses.size() || far(*centre[k], *centre[next]);
    if (!last || ends_run || far(*last, *centre[k])) {
      out[k] = poses[k];
      last = centre[k];
    }
  }
  return out;
}

Result<std::vector<MosaicLayer>> PoseSetLayers(const Scan& scan, const std::vector<std::optional<Affine2>>& poses,
                                               const std::vector<MosaicBlend>& blends, const std::string& plain_name,
                                               const std::string& plain_label, const PhotometryOptions& photometry_options,
                                               std::vector<ScanIssue>* issues,
                                               std::shared_ptr<const Photometry>* photometry, int composite_views) {
  const auto thinned = ThinPoses(poses, scan.meta.width, scan.meta.height, composite_views);
  std::shared_ptr<const Photometry> model;
  for (const MosaicBlend blend : blends) {
    if (blend == MosaicBlend::kPlain || blend == MosaicBlend::kPlainHeat || model) continue;
    auto estimate = EstimatePhotometry(scan, thinned, photometry_options, issues);
    if (!estimate.ok()) return estimate.error();
    model = std::make_shared<const Photometry>(std::move(*estimate));
  }
  if (photometry) *photometry = model;
  std::vector<MosaicLayer> layers;
  for (const MosaicBlend blend : blends) {
    MosaicLayer layer;
    layer.name = blend == MosaicBlend::kPlain ? plain_name : NameOf(blend);
    layer.label = blend == MosaicBlend::kPlain ? plain_label : NameOf(blend);
    if (blend == MosaicBlend::kBeeFree) layer.label = "bee-free";
    if (blend == MosaicBlend::kViews) layer.label = "bee-free views";
    layer.poses = blend == MosaicBlend::kPlain || blend == MosaicBlend::kPlainHeat ? poses : thinned;
    layer.blend = blend;
    layer.photometry = model;
    layers.push_back(std::move(layer));
  }
  return layers;
}

Result<FlatMosaic> WriteMosaicPng(const Scan& scan, const MosaicLayer& layer, const MosaicOptions& options,
                                  const fs::path& png) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"mosaic: " + why};
  if (Status st = CheckLayers(scan, {layer}); !st.ok()) return st.error();
  auto canvas = PlanCanvas(scan, {layer}, options);
  if (!canvas.ok()) return canvas.error();
  constexpr int64_t kMaxFlatPixels = int64_t(1) << 31;  // what one cv::Mat and one PNG can hold
  if (int64_t(canvas->width) * canvas->height > kMaxFlatPixels)
    return Error{"mosaic: the " + std::to_string(canvas->width) + " x " + std::to_string(canvas->height) +
                 " px canvas does not fit one PNG; use the Deep Zoom output or a smaller --scale"};
  LayerRender render;
  auto image = RenderImage(scan, layer, *canvas, options, &render);
  if (!image.ok()) return image.error();
  std::vector<uchar> bytes;
  if (!cv::imencode(".png", *image, bytes)) return Error::At(png.string(), 0, "cannot encode the PNG");
  if (Status st = WriteFileAtomically(png, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
      !st.ok())
    return st.error();
  FlatMosaic out;
  out.width = canvas->width;
  out.height = canvas->height;
  out.origin_x = canvas->origin_x;
  out.origin_y = canvas->origin_y;
  out.pixel_size = 1.0 / canvas->scale;
  out.frames = render.frames_drawn;
  out.issues = std::move(render.issues);
  const nlohmann::json sidecar = {{"format", "combwatch-mosaic-png/1"},
                                  {"layer", layer.name},
                                  {"blend", NameOf(layer.blend)},
                                  {"width", out.width},
                                  {"height", out.height},
                                  {"origin", {out.origin_x, out.origin_y}},
                                  {"pixel_size", {out.pixel_size, out.pixel_size}}};
  fs::path json = png;
  json += ".json";
  if (Status st = WriteFileAtomically(json, sidecar.dump(1) + "\n"); !st.ok()) return st.error();
  return out;
}

}  // namespace combwatch
