// Tests of the safetensors reader / writer against hand-built file bytes and known F16 codes.
#include <dlf/network/safetensors.h>

#include <dlf/core/file_util.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include "common/test_util.h"

namespace dlf::network {
namespace {

// Builds file bytes: 8-byte LE header length, header text, data bytes.
std::vector<unsigned char> MakeFile(const std::string& header,
                                    const std::vector<unsigned char>& data) {
  std::vector<unsigned char> b(8 + header.size() + data.size());
  const uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) b[i] = static_cast<unsigned char>((n >> (8 * i)) & 0xFF);
  std::memcpy(b.data() + 8, header.data(), header.size());
  if (!data.empty()) std::memcpy(b.data() + 8 + header.size(), data.data(), data.size());
  return b;
}

std::vector<unsigned char> FloatBytes(const std::vector<float>& v) {
  std::vector<unsigned char> b(v.size() * 4);
  std::memcpy(b.data(), v.data(), b.size());
  return b;
}

std::string WriteBytes(const std::string& dir, const std::string& name,
                       const std::vector<unsigned char>& b) {
  const std::string path = dir + "/" + name;
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
  return path;
}

TEST(SafeTensorsTest, ReadsHandBuiltFile) {
  // Two tensors: "a" F32 [2,2] = 1,2,3,4 and "b" F16 [3] = 1.0 (0x3C00), -2.0 (0xC000), 0.5
  // (0x3800).
  std::vector<unsigned char> data = FloatBytes({1, 2, 3, 4});
  for (uint16_t h : {0x3C00, 0xC000, 0x3800}) {
    data.push_back(static_cast<unsigned char>(h & 0xFF));
    data.push_back(static_cast<unsigned char>(h >> 8));
  }
  const std::string header =
      R"({"__metadata__":{"k":"v"},"a":{"dtype":"F32","shape":[2,2],"data_offsets":[0,16]},)"
      R"("b":{"dtype":"F16","shape":[3],"data_offsets":[16,22]}})";
  const std::string dir = testing::MakeTempDir("st_read");
  auto r = ReadSafeTensors(WriteBytes(dir, "x.safetensors", MakeFile(header, data)));
  ASSERT_TRUE(r.ok()) << r.message();
  ASSERT_EQ(r->tensors.size(), 2u);
  EXPECT_EQ(r->metadata.at("k"), "v");
  const TensorData& a = r->tensors.at("a");
  EXPECT_EQ(a.dtype, "F32");
  EXPECT_EQ(a.shape, (std::vector<int64_t>{2, 2}));
  EXPECT_EQ(a.values, (std::vector<float>{1, 2, 3, 4}));
  const TensorData& b = r->tensors.at("b");
  EXPECT_EQ(b.dtype, "F16");
  EXPECT_EQ(b.values, (std::vector<float>{1.0f, -2.0f, 0.5f}));
}

TEST(SafeTensorsTest, HalfConversionKnownValues) {
  // Reference codes from the IEEE 754 binary16 definition.
  EXPECT_EQ(HalfToFloat(0x0000), 0.0f);
  EXPECT_TRUE(std::signbit(HalfToFloat(0x8000)));
  EXPECT_EQ(HalfToFloat(0x3C00), 1.0f);
  EXPECT_EQ(HalfToFloat(0x3555), 0.333251953125f);
  EXPECT_EQ(HalfToFloat(0x7BFF), 65504.0f);
  EXPECT_EQ(HalfToFloat(0x0001), std::ldexp(1.0f, -24));  // smallest subnormal
  EXPECT_EQ(HalfToFloat(0x0400), std::ldexp(1.0f, -14));  // smallest normal
  EXPECT_EQ(HalfToFloat(0xFC00), -std::numeric_limits<float>::infinity());
  EXPECT_TRUE(std::isnan(HalfToFloat(0x7E00)));

  EXPECT_EQ(FloatToHalf(1.0f), 0x3C00);
  EXPECT_EQ(FloatToHalf(-2.0f), 0xC000);
  EXPECT_EQ(FloatToHalf(65504.0f), 0x7BFF);
  EXPECT_EQ(FloatToHalf(70000.0f), 0x7C00);
  EXPECT_EQ(FloatToHalf(1.0f / 3.0f), 0x3555);
  EXPECT_EQ(FloatToHalf(std::ldexp(1.0f, -24)), 0x0001);
  EXPECT_EQ(FloatToHalf(std::ldexp(1.0f, -26)), 0x0000);  // below half the smallest subnormal
  // 1 + 2^-11 lies exactly between 1 and 1 + 2^-10: ties to even (1.0).
  EXPECT_EQ(FloatToHalf(1.0f + std::ldexp(1.0f, -11)), 0x3C00);
  // 1 + 3*2^-11 lies between 1+2^-10 (odd) and 1+2^-9 (even): rounds up to 0x3C02.
  EXPECT_EQ(FloatToHalf(1.0f + 3 * std::ldexp(1.0f, -11)), 0x3C02);
  EXPECT_EQ(FloatToHalf(std::numeric_limits<float>::infinity()), 0x7C00);
  EXPECT_TRUE(std::isnan(HalfToFloat(FloatToHalf(std::numeric_limits<float>::quiet_NaN()))));
}

TEST(SafeTensorsTest, RoundTripF32AndF16) {
  SafeTensors st;
  st.metadata["dlf.format"] = "deeplidarflow-weights";
  st.tensors["w"] = {"F32", {2, 3}, {0.1f, -1.5f, 3.25f, 1e-3f, 7.0f, -0.0f}};
  st.tensors["scalar"] = {"F32", {}, {42.0f}};
  st.tensors["empty"] = {"F32", {0, 4}, {}};
  const std::string dir = testing::MakeTempDir("st_rt");
  ASSERT_TRUE(WriteSafeTensors(dir + "/a.safetensors", st).ok());
  auto r = ReadSafeTensors(dir + "/a.safetensors");
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->metadata, st.metadata);
  ASSERT_EQ(r->tensors.size(), 3u);
  for (const auto& [name, t] : st.tensors) {
    EXPECT_EQ(r->tensors.at(name).shape, t.shape) << name;
    EXPECT_EQ(r->tensors.at(name).values, t.values) << name;
    EXPECT_EQ(r->tensors.at(name).dtype, "F32");
  }
  ASSERT_TRUE(WriteSafeTensors(dir + "/h.safetensors", st, /*fp16=*/true).ok());
  auto h = ReadSafeTensors(dir + "/h.safetensors");
  ASSERT_TRUE(h.ok()) << h.message();
  const TensorData& w = h->tensors.at("w");
  EXPECT_EQ(w.dtype, "F16");
  // Exactly representable values survive; others within half precision (2^-11 relative).
  EXPECT_EQ(w.values[1], -1.5f);
  EXPECT_EQ(w.values[2], 3.25f);
  EXPECT_NEAR(w.values[0], 0.1f, 0.1f * 4.9e-4f);
  EXPECT_NEAR(w.values[3], 1e-3f, 1e-3f * 4.9e-4f);
  // The file is 8 + header (padded to a multiple of 8) + 2 bytes per element.
  std::vector<unsigned char> bytes;
  ASSERT_TRUE(ReadFileBytes(dir + "/h.safetensors", &bytes).ok());
  uint64_t hl;
  std::memcpy(&hl, bytes.data(), 8);
  EXPECT_EQ(hl % 8, 0u);
  EXPECT_EQ(bytes.size(), 8 + hl + 2 * 7);
}

TEST(SafeTensorsTest, OtherDtypesListedOrConverted) {
  // U8 converted; BOOL listed with empty values.
  std::vector<unsigned char> data = {0, 7, 255, 1, 0};
  const std::string header =
      R"({"u":{"dtype":"U8","shape":[3],"data_offsets":[0,3]},"m":{"dtype":"BOOL","shape":[2],"data_offsets":[3,5]}})";
  auto r = ParseSafeTensors(MakeFile(header, data), "mem");
  ASSERT_TRUE(r.ok()) << r.message();
  EXPECT_EQ(r->tensors.at("u").values, (std::vector<float>{0, 7, 255}));
  EXPECT_EQ(r->tensors.at("m").dtype, "BOOL");
  EXPECT_TRUE(r->tensors.at("m").values.empty());
}

// Each corruption yields an error naming the file and the problem.
TEST(SafeTensorsTest, CorruptFilesGiveClearErrors) {
  const std::string dir = testing::MakeTempDir("st_bad");
  const std::vector<unsigned char> data = FloatBytes({1, 2, 3, 4});
  struct Case {
    std::string name;
    std::vector<unsigned char> bytes;
    std::string expect;
  };
  std::vector<unsigned char> huge_len = MakeFile("{}", {});
  huge_len[5] = 1;  // header length ~ 2^40
  std::vector<unsigned char> full =
      MakeFile(R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[0,16]}})", data);
  std::vector<unsigned char> truncated(full.begin(), full.end() - 3);
  const std::vector<Case> cases = {
      {"short", {1, 2, 3}, "shorter than the 8-byte"},
      {"huge_len", huge_len, "exceeds the file size"},
      {"badjson", MakeFile("{\"a\": [", data), "not valid JSON"},
      {"notobject", MakeFile("[1,2]", data), "not an object"},
      {"truncated", truncated, "out of range"},
      {"offsets", MakeFile(R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[0,20]}})", data),
       "out of range"},
      {"reversed", MakeFile(R"({"a":{"dtype":"F32","shape":[0],"data_offsets":[8,4]}})", data),
       "out of range"},
      {"sizemismatch", MakeFile(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,16]}})", data),
       "does not match"},
      {"overlap",
       MakeFile(
           R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})",
           data),
       "overlap"},
      {"dtype", MakeFile(R"({"a":{"dtype":"Q7","shape":[4],"data_offsets":[0,16]}})", data),
       "unknown dtype"},
      {"noshape", MakeFile(R"({"a":{"dtype":"F32","data_offsets":[0,16]}})", data), "shape"},
      {"negshape", MakeFile(R"({"a":{"dtype":"F32","shape":[-4],"data_offsets":[0,16]}})", data),
       "non-negative"},
      {"meta", MakeFile(R"({"__metadata__":{"k":3}})", data), "not a string"},
      // The format forbids duplicate keys, holes and bytes after the last tensor.
      {"dupkey",
       MakeFile(
           R"({"a":{"dtype":"F32","shape":[4],"data_offsets":[0,16]},"a":{"dtype":"F32","shape":[4],"data_offsets":[0,16]}})",
           data),
       "key 'a' twice"},
      {"dupnested",
       MakeFile(R"({"a":{"dtype":"F32","dtype":"F16","shape":[4],"data_offsets":[0,16]}})", data),
       "key 'dtype' twice"},
      {"trailing", MakeFile(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,12]}})", data),
       "4 trailing bytes"},
      {"hole", MakeFile(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[4,16]}})", data),
       "unindexed bytes"},
  };
  for (const Case& c : cases) {
    const std::string path = WriteBytes(dir, c.name + ".safetensors", c.bytes);
    auto r = ReadSafeTensors(path);
    ASSERT_FALSE(r.ok()) << c.name;
    EXPECT_NE(r.message().find(path), std::string::npos) << c.name << ": " << r.message();
    EXPECT_NE(r.message().find(c.expect), std::string::npos) << c.name << ": " << r.message();
  }
  auto missing = ReadSafeTensors(dir + "/does_not_exist.safetensors");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.message().find("does_not_exist.safetensors"), std::string::npos);
}

TEST(SafeTensorsTest, WriteRejectsInconsistentTensor) {
  SafeTensors st;
  st.tensors["bad"] = {"F32", {2, 2}, {1, 2, 3}};
  const std::string dir = testing::MakeTempDir("st_wbad");
  Status s = WriteSafeTensors(dir + "/x.safetensors", st);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("bad"), std::string::npos);
  std::ifstream f(dir + "/x.safetensors");
  EXPECT_FALSE(f.good()) << "no partial output";
}

}  // namespace
}  // namespace dlf::network
