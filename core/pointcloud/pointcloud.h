// Point clouds and their files: PLY (ascii, binary_little_endian,
// binary_big_endian) and PCD v0.7 (ascii, binary, binary_compressed).
//
// A PointCloud is the x, y, z of each point, in the file's units and frame, in
// file order. Readers accept any numeric property type for x, y and z and read
// past every other property and element (faces, colours, normals); they do not
// keep them. Non-finite points (the NaN holes of an organised depth image) are
// kept as they are, so nothing is lost; RemoveNonFinite drops them.
//
// Readers are strict: a header that does not parse, counts that disagree
// (FIELDS/SIZE/TYPE/COUNT, WIDTH*HEIGHT vs POINTS, an element's count vs its
// rows), a body cut short or one longer than declared, and a compressed block
// that does not decompress to the declared size are errors that name the file
// and, where there is one, the line. Writers store x, y, z as float32.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/result.h"

namespace combwatch::pointcloud {

struct PointCloud {
  std::vector<Eigen::Vector3f> points;
  size_t size() const { return points.size(); }
  bool empty() const { return points.empty(); }
};

enum class PlyFormat { kAscii, kBinaryLittleEndian, kBinaryBigEndian };
enum class PcdFormat { kAscii, kBinary, kBinaryCompressed };

Result<PointCloud> ReadPly(const std::filesystem::path& path);
Result<PointCloud> ReadPcd(const std::filesystem::path& path);
// By extension: .ply or .pcd (case-insensitive); anything else is an error.
Result<PointCloud> ReadPointCloud(const std::filesystem::path& path);

Status WritePly(const std::filesystem::path& path, const PointCloud& cloud, PlyFormat format);
Status WritePcd(const std::filesystem::path& path, const PointCloud& cloud, PcdFormat format);

// Parses from memory; `name` stands for the file in error messages.
Result<PointCloud> ParsePly(const std::string& bytes, const std::string& name);
Result<PointCloud> ParsePcd(const std::string& bytes, const std::string& name);

// The LZF block format of PCD's binary_compressed (liblzf's, as PCL writes it).
std::vector<uint8_t> LzfCompress(const uint8_t* data, size_t size);
// Fails unless the stream is well formed and decodes to exactly `expected_size` bytes.
Result<std::vector<uint8_t>> LzfDecompress(const uint8_t* data, size_t size, size_t expected_size);

// The finite points, in order.
PointCloud RemoveNonFinite(const PointCloud& cloud);

}  // namespace combwatch::pointcloud
