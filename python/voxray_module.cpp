// The `voxray` Python module (pybind11 + numpy): load or wrap a volume, render it from a
// scene given as a dict, get the picture back as a numpy array. A thin front end like the
// CLI: the work is done by io and render/scene_renderer, so that a scene gives the same
// picture here as with `voxray render`, and errors carry the CLI's messages.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <cstring>
#include <filesystem>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/image.h"
#include "core/memory_budget.h"
#include "core/scene.h"
#include "core/volume.h"
#include "io/load_volume.h"
#include "io/png_io.h"
#include "io/scene_file.h"
#include "render/scene_renderer.h"

namespace py = pybind11;
using nlohmann::json;
using voxray::Error;
using voxray::ScalarType;
using voxray::Volume;

namespace {

// numpy dtype of each voxel type, and back.
py::dtype dtypeOf(ScalarType type) {
  return voxray::visitScalarType(type, [](auto tag) { return py::dtype::of<decltype(tag)>(); });
}

// By kind and size, so that a byte-swapped '>u2' is a uint16 too (it is then copied).
std::optional<ScalarType> scalarTypeOfDtype(const py::dtype& dtype) {
  for (ScalarType t : {ScalarType::u8, ScalarType::i8, ScalarType::u16, ScalarType::i16, ScalarType::u32,
                       ScalarType::i32, ScalarType::f32, ScalarType::f64}) {
    py::dtype native = dtypeOf(t);
    if (dtype.kind() == native.kind() && dtype.itemsize() == native.itemsize()) return t;
  }
  return std::nullopt;
}

glm::dvec3 vec3Arg(const py::handle& value, const char* name) {
  std::vector<double> v;
  try {
    v = value.cast<std::vector<double>>();
  } catch (const py::cast_error&) {
    throw Error(std::string(name) + ": expected 3 numbers");
  }
  if (v.size() != 3) throw Error(std::string(name) + ": expected 3 numbers, got " + std::to_string(v.size()));
  return {v[0], v[1], v[2]};
}

// Wraps a (nz, ny, nx) array, x fastest as in the files. A C-contiguous array in native
// byte order of a voxel type is borrowed, not copied: the volume keeps the array alive.
// Any other layout is copied once into that form.
std::shared_ptr<Volume> volumeFromArray(py::array array, const py::object& spacing, const py::object& origin,
                                        const py::object& direction) {
  if (array.ndim() != 3)
    throw Error("Volume: expected a 3D array of shape (nz, ny, nx), got " + std::to_string(array.ndim()) + " dimensions");
  auto type = scalarTypeOfDtype(array.dtype());
  if (!type)
    throw Error("Volume: unsupported dtype '" + py::str(array.dtype()).cast<std::string>() +
                "' (use uint8, int8, uint16, int16, uint32, int32, float32 or float64)");
  // Gives a C-ordered, aligned, native-endian array: the same object when it already is one.
  py::array contiguous = py::array::ensure(array, py::array::c_style | py::array::forcecast);
  if (!contiguous || !contiguous.dtype().equal(dtypeOf(*type)))
    contiguous = py::module_::import("numpy").attr("ascontiguousarray")(array, dtypeOf(*type));

  auto volume = std::make_shared<Volume>();
  volume->dims = {contiguous.shape(2), contiguous.shape(1), contiguous.shape(0)};
  volume->type = *type;
  volume->source = "numpy array";
  if (!spacing.is_none()) volume->spacing = vec3Arg(spacing, "spacing");
  if (!origin.is_none()) volume->origin = vec3Arg(origin, "origin");
  if (!direction.is_none()) {
    std::vector<std::vector<double>> rows;
    try {
      rows = direction.cast<std::vector<std::vector<double>>>();
    } catch (const py::cast_error&) {
      throw Error("direction: expected a 3x3 matrix of numbers");
    }
    if (rows.size() != 3 || rows[0].size() != 3 || rows[1].size() != 3 || rows[2].size() != 3)
      throw Error("direction: expected a 3x3 matrix (rows; its columns are the index axes)");
    for (int row = 0; row < 3; ++row)
      for (int col = 0; col < 3; ++col) volume->direction[col][row] = rows[row][col];
  }
  // The owner holds a reference to the array; dropping it needs the interpreter lock.
  auto* owner = new py::object(contiguous);
  std::shared_ptr<const void> keep(owner, [](const void* p) {
    py::gil_scoped_acquire gil;
    delete static_cast<const py::object*>(p);
  });
  // The renderers only read the voxels, so a read-only array (np.frombuffer, a memory map)
  // is borrowed too.
  volume->data = voxray::VoxelStorage::borrow(static_cast<std::byte*>(const_cast<void*>(contiguous.data())),
                                              std::size_t(contiguous.nbytes()), std::move(keep));
  voxray::computeRange(*volume);
  voxray::validateVolume(*volume);
  return volume;
}

std::shared_ptr<Volume> loadPath(const std::filesystem::path& path, const std::optional<std::string>& series) {
  voxray::VolumeDesc desc;
  desc.path = path;
  if (series) {
    if (series->empty()) throw Error("series: must be a SeriesInstanceUID (or None for the largest series)");
    desc.series = *series;
  }
  py::gil_scoped_release release;
  return std::make_shared<Volume>(voxray::loadVolume(desc));
}

// A scene dict, nested as in the JSON file ({"render": {"mode": "mip"}}) or with dotted
// keys as in --set ({"render.mode": "mip"}), or both, as the scene's JSON object.
json sceneJson(const py::object& scene) {
  json root = json::object();
  if (scene.is_none()) return root;
  if (!py::isinstance<py::dict>(scene)) throw Error("scene: expected a dict");
  // Python's json module turns nested dicts, lists and numbers into text; numpy values
  // (np.float32, arrays of points) go through their tolist().
  py::object dumps = py::module_::import("json").attr("dumps");
  py::cpp_function to_list([](const py::object& o) -> py::object {
    if (py::hasattr(o, "tolist")) return o.attr("tolist")();
    throw Error("scene: a value of type " + py::str(py::type::of(o).attr("__name__")).cast<std::string>() +
                " is not a number, string, list or dict");
  });
  for (auto [key, value] : scene.cast<py::dict>()) {
    std::string name = py::str(key);
    std::string text;
    try {
      text = dumps(value, py::arg("default") = to_list, py::arg("allow_nan") = false).cast<std::string>();
    } catch (py::error_already_set& e) {
      if (!e.matches(PyExc_ValueError)) throw;
      throw Error("scene key '" + name + "': NaN and infinite numbers are not allowed");
    }
    json parsed = json::parse(text);
    if (name.find('.') == std::string::npos && parsed.is_object() && root.contains(name) && root[name].is_object())
      root[name].update(parsed, /*merge_objects=*/true);
    else
      voxray::setDottedKey(root, name, std::move(parsed), "scene key '" + name + "'");
  }
  return root;
}

py::array_t<std::uint8_t> render(const py::object& subject, const py::object& scene_arg, const std::string& renderer,
                                 int threads) {
  json root = sceneJson(scene_arg);
  std::shared_ptr<Volume> volume;
  if (py::isinstance<Volume>(subject)) {
    volume = subject.cast<std::shared_ptr<Volume>>();
  } else if (py::isinstance<py::array>(subject)) {
    volume = volumeFromArray(subject.cast<py::array>(), py::none(), py::none(), py::none());
  } else if (py::isinstance<py::str>(subject) || py::hasattr(subject, "__fspath__")) {
    root["volume"]["path"] = py::str(py::module_::import("os").attr("fspath")(subject)).cast<std::string>();
  } else if (!subject.is_none()) {
    throw Error("render: expected a voxray.Volume, a numpy array or a path");
  }
  voxray::Scene scene = voxray::sceneFromJson(root, "scene", std::filesystem::current_path());
  if (threads < 0 || threads > voxray::kMaxRenderThreads)
    throw Error("threads: must be from 1 to " + std::to_string(voxray::kMaxRenderThreads) + ", or 0 for all (as --threads)");
  // The caller may have written to a borrowed array since it was wrapped.
  if (volume && volume->data.borrowed()) voxray::computeRange(*volume);
  voxray::Image image;
  std::vector<std::string> warnings;
  {
    py::gil_scoped_release release;
    if (!volume) {
      if (scene.volume.path.empty()) throw Error("render: give a volume, or a scene with 'volume.path'");
      volume = std::make_shared<Volume>(voxray::loadVolume(scene.volume));
    }
    voxray::SceneRenderer scene_renderer(*volume, voxray::parseRendererKind(renderer), threads);
    image = scene_renderer.render(scene, nullptr, &warnings);
  }
  // What a TF file holds that voxray cannot use: a UserWarning each, as the CLI's
  // "voxray: warning:" lines.
  for (const std::string& w : warnings) py::module_::import("warnings").attr("warn")(w);
  std::vector<std::uint8_t> rgba = voxray::toRgba8(image);
  py::array_t<std::uint8_t> out({image.height, image.width, 4});
  std::memcpy(out.mutable_data(), rgba.data(), rgba.size());
  return out;
}

void savePng(const std::filesystem::path& path, const py::array& image) {
  auto pixels = py::array_t<std::uint8_t, py::array::c_style>::ensure(image);
  if (!pixels || !image.dtype().equal(py::dtype::of<std::uint8_t>()) || pixels.ndim() != 3 ||
      (pixels.shape(2) != 4 && pixels.shape(2) != 3))
    throw Error(path.string() + ": expected a uint8 array of shape (height, width, 4) or (height, width, 3)");
  const int height = int(pixels.shape(0)), width = int(pixels.shape(1)), channels = int(pixels.shape(2));
  if (width < 1 || height < 1) throw Error(path.string() + ": an image needs at least one pixel");
  std::vector<std::uint8_t> rgba(std::size_t(width) * height * 4, 255);
  const std::uint8_t* src = pixels.data();
  for (std::size_t i = 0; i < std::size_t(width) * height; ++i)
    for (int c = 0; c < channels; ++c) rgba[i * 4 + c] = src[i * channels + c];
  voxray::writePngAtomic(path, width, height, rgba);
}

py::array_t<std::uint8_t> readPng(const std::filesystem::path& path) {
  voxray::Rgba8Image png = voxray::readPng(path);
  py::array_t<std::uint8_t> out({png.height, png.width, 4});
  std::memcpy(out.mutable_data(), png.rgba.data(), png.rgba.size());
  return out;
}

py::array voxelArray(const std::shared_ptr<Volume>& volume, py::handle self) {
  // A read-only view of the voxels (nz, ny, nx) that keeps the volume alive.
  const std::size_t item = voxray::scalarTypeSize(volume->type);
  const auto& d = volume->dims;
  py::array view(dtypeOf(volume->type), {d[2], d[1], d[0]},
                 {std::int64_t(item) * d[0] * d[1], std::int64_t(item) * d[0], std::int64_t(item)},
                 volume->data.data(), self);
  py::detail::array_proxy(view.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return view;
}

}  // namespace

PYBIND11_MODULE(voxray, m) {
  m.doc() = "voxray: ray-marching volume renderer (load, wrap and render 3D scalar volumes)";
  static py::exception<Error> error_type(m, "Error", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Error& e) {
      error_type(e.what());
    }
  });

  py::class_<Volume, std::shared_ptr<Volume>>(m, "Volume", "A scalar volume with its geometry (mm, world = origin + direction * spacing * index).")
      .def(py::init(&volumeFromArray), py::arg("array"), py::kw_only(), py::arg("spacing") = py::none(),
           py::arg("origin") = py::none(), py::arg("direction") = py::none(),
           "Wraps a C-ordered numpy array of shape (nz, ny, nx), x fastest; borrowed without a copy when it is "
           "C-contiguous and native-endian.")
      .def_property_readonly("dims", [](const Volume& v) { return py::make_tuple(v.dims[0], v.dims[1], v.dims[2]); },
                             "(nx, ny, nz)")
      .def_property_readonly("shape", [](const Volume& v) { return py::make_tuple(v.dims[2], v.dims[1], v.dims[0]); },
                             "(nz, ny, nx), the shape of `array`")
      .def_property_readonly("type", [](const Volume& v) { return std::string(voxray::scalarTypeName(v.type)); })
      .def_property_readonly("dtype", [](const Volume& v) { return dtypeOf(v.type); })
      .def_property_readonly("spacing", [](const Volume& v) { return py::make_tuple(v.spacing.x, v.spacing.y, v.spacing.z); })
      .def_property_readonly("origin", [](const Volume& v) { return py::make_tuple(v.origin.x, v.origin.y, v.origin.z); })
      .def_property_readonly("direction",
                             [](const Volume& v) {
                               py::list rows;
                               for (int row = 0; row < 3; ++row)
                                 rows.append(py::make_tuple(v.direction[0][row], v.direction[1][row], v.direction[2][row]));
                               return rows;
                             },
                             "3x3, rows; its columns are the world directions of the index axes")
      .def_property_readonly("range", [](const Volume& v) { return py::make_tuple(v.range[0], v.range[1]); })
      .def_property_readonly("source", [](const Volume& v) { return v.source; })
      .def_property_readonly("borrowed", [](const Volume& v) { return v.data.borrowed(); },
                             "True when the voxels are a numpy array's memory, not a copy")
      .def_property_readonly("array", [](py::object self) { return voxelArray(self.cast<std::shared_ptr<Volume>>(), self); },
                             "read-only numpy view of the voxels, shape (nz, ny, nx)")
      .def("__repr__", [](const Volume& v) {
        return "<voxray.Volume " + std::to_string(v.dims[0]) + "x" + std::to_string(v.dims[1]) + "x" +
               std::to_string(v.dims[2]) + " " + voxray::scalarTypeName(v.type) + " from " + v.source + ">";
      });

  m.def("load", &loadPath, py::arg("path"), py::arg("series") = py::none(),
        "Reads a volume file or folder (every format `voxray info` reads); `series` picks a DICOM series by its "
        "SeriesInstanceUID (default: the largest).");
  m.def("render", &render, py::arg("volume"), py::arg("scene") = py::none(), py::kw_only(),
        py::arg("renderer") = "cpu", py::arg("threads") = 0,
        "Renders a voxray.Volume, a numpy array or a volume path with a scene dict (nested as in the scene "
        "JSON, or dotted keys as in --set). Returns a uint8 array of shape (height, width, 4), straight alpha.");
  m.def("save_png", &savePng, py::arg("path"), py::arg("image"),
        "Writes a (height, width, 4 or 3) uint8 array as a PNG, atomically.");
  m.def("read_png", &readPng, py::arg("path"), "Reads a PNG as a (height, width, 4) uint8 array.");
  m.def("presets", &voxray::presetNames, "Names of the shipped transfer-function presets.");
  m.def(
      "set_max_memory",
      [](py::object size) {
        std::uint64_t bytes = 0;  // None: back to the default
        if (py::isinstance<py::str>(size)) {
          const std::string text = size.cast<std::string>();
          const auto parsed = voxray::parseByteSize(text);
          if (!parsed)
            throw voxray::Error("max memory '" + text + "': expected a size in bytes, or with K, M, G or T, e.g. 512M");
          bytes = *parsed;
        } else if (!size.is_none()) {
          const long long value = size.cast<long long>();
          if (value <= 0) throw voxray::Error("max memory " + std::to_string(value) + ": must be positive");
          bytes = std::uint64_t(value);
        }
        voxray::setMemoryBudget(bytes);
      },
      py::arg("size"),
      "Sets the memory budget for a volume and for a picture, as `--max-memory`: bytes (int) or a string "
      "such as '512M' or '2G'; None restores the default (half the physical memory).");
  m.def("max_memory", &voxray::memoryBudget, "The memory budget in force, in bytes.");
}
