// Tests of the TensorFlow tensor-bundle reader (dlf/network/tf_bundle.h) on the real bundles of
// ../shared/data/tf-bundles (contents documented in its README), on corrupted copies of them,
// and on bundles made by the test-only writer.
#include <dlf/network/tf_bundle.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>

#include "common/test_util.h"
#include "network/tf_bundle_writer.h"

namespace dlf::network {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}
void WriteAll(const std::string& path, const std::string& s) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(s.data(), static_cast<std::streamsize>(s.size()));
}
std::vector<std::string> Names(const TfBundle& b) {
  std::vector<std::string> n;
  for (const auto& t : b.tensors()) n.push_back(t.name);
  return n;
}
float Scalar(const TfBundle& b, const std::string& name) {
  auto v = b.ReadFloat(name);
  EXPECT_TRUE(v.ok()) << v.message();
  if (!v.ok() || v->size() != 1) return -12345.f;
  return (*v)[0];
}
// Copies a shared bundle into a fresh temp folder; returns the new prefix.
std::string CopyBundle(const std::string& src_dir, const std::string& tag) {
  const std::string dir = dlf::testing::MakeTempDir(tag);
  fs::copy_file(src_dir + "/variables.index", dir + "/variables.index");
  fs::copy_file(src_dir + "/variables.data-00000-of-00001", dir + "/variables.data-00000-of-00001");
  return dir + "/variables";
}

// --- CRC32C on published vectors (RFC 3720 appendix B.4 and the usual check value) ---
TEST(TfBundleCrcTest, MatchesPublishedVectors) {
  EXPECT_EQ(tfformat::Crc32c("123456789", 9), 0xE3069283u);
  std::string zeros(32, '\0'), ones(32, '\xff'), inc(32, '\0'), dec(32, '\0');
  for (int i = 0; i < 32; ++i) inc[i] = static_cast<char>(i), dec[i] = static_cast<char>(31 - i);
  EXPECT_EQ(tfformat::Crc32c(zeros.data(), 32), 0x8A9136AAu);
  EXPECT_EQ(tfformat::Crc32c(ones.data(), 32), 0x62A8AB43u);
  EXPECT_EQ(tfformat::Crc32c(inc.data(), 32), 0x46DD794Eu);
  EXPECT_EQ(tfformat::Crc32c(dec.data(), 32), 0x113FDB5Cu);
  // Extending in pieces equals one pass.
  EXPECT_EQ(tfformat::Crc32cExtend(tfformat::Crc32c("1234", 4), "56789", 5), 0xE3069283u);
}

TEST(TfBundleCrcTest, MaskMatchesDefinition) {
  // mask(c) = ((c >> 15) | (c << 17)) + 0xa282ead8, computed by hand for two values.
  EXPECT_EQ(tfformat::MaskCrc32c(0u), 0xa282ead8u);
  EXPECT_EQ(tfformat::MaskCrc32c(0x00008000u), 0x00000001u + 0xa282ead8u);
  for (uint32_t c : {0u, 1u, 0xE3069283u, 0xffffffffu})
    EXPECT_EQ(tfformat::UnmaskCrc32c(tfformat::MaskCrc32c(c)), c);
}

// --- The real bundles ---
TEST(TfBundleRealTest, HalfPlusTwoGpuUncompressed) {
  DLF_REQUIRE_SHARED_DATA("tf-bundles/saved_model_half_plus_two_gpu");
  auto b = TfBundle::Open(shared_dir + "/tf-bundles/saved_model_half_plus_two_gpu/variables");
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_THAT(Names(*b), ElementsAre("a", "b", "c"));
  EXPECT_EQ(b->num_shards(), 1);
  EXPECT_EQ(b->index_stats().num_snappy_blocks, 0);
  EXPECT_GE(b->index_stats().num_data_blocks, 1);
  for (const auto& t : b->tensors()) {
    EXPECT_EQ(t.dtype, 1) << t.name;
    EXPECT_TRUE(t.shape.empty()) << t.name;
    EXPECT_EQ(t.size, 4) << t.name;
  }
  EXPECT_EQ(Scalar(*b, "a"), 0.5f);
  EXPECT_EQ(Scalar(*b, "b"), 2.0f);
  EXPECT_EQ(Scalar(*b, "c"), 3.0f);
}

TEST(TfBundleRealTest, HalfPlusTwoCpuSnappyCompressed) {
  DLF_REQUIRE_SHARED_DATA("tf-bundles/saved_model_half_plus_two_cpu");
  const std::string prefix = shared_dir + "/tf-bundles/saved_model_half_plus_two_cpu/variables";
  // Independent of the reader: follow the footer's index handle to the (uncompressed) index
  // block, take its single entry's data-block handle, and check that the type byte after that
  // data block is 1 = Snappy. Every varint in this 172-byte file is a single byte.
  const std::string raw = ReadAll(prefix + ".index");
  ASSERT_EQ(raw.size(), 172u);
  const size_t f = raw.size() - 48;
  const size_t index_off = static_cast<unsigned char>(raw[f + 2]);
  const size_t index_size = static_cast<unsigned char>(raw[f + 3]);
  ASSERT_EQ(raw[index_off + index_size], 0) << "index block expected uncompressed";
  // entry: shared=0, non_shared=1, value_len=2, key (1 byte), handle {offset, size}
  ASSERT_EQ(raw[index_off + 0], 0);
  ASSERT_EQ(raw[index_off + 1], 1);
  ASSERT_EQ(raw[index_off + 2], 2);
  const size_t data_off = static_cast<unsigned char>(raw[index_off + 4]);
  const size_t data_size = static_cast<unsigned char>(raw[index_off + 5]);
  EXPECT_EQ(raw[data_off + data_size], 1) << "data block not marked Snappy";

  auto b = TfBundle::Open(prefix);
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_THAT(Names(*b), ElementsAre("a", "a2", "b", "c", "c2"));
  EXPECT_GT(b->index_stats().num_snappy_blocks, 0);
  EXPECT_EQ(Scalar(*b, "a"), 0.5f);
  EXPECT_EQ(Scalar(*b, "a2"), 0.5f);
  EXPECT_EQ(Scalar(*b, "b"), 2.0f);
  EXPECT_EQ(Scalar(*b, "c"), 3.0f);
  EXPECT_EQ(Scalar(*b, "c2"), 3.0f);
}

TEST(TfBundleRealTest, HalfPlusTwoMklShapes) {
  DLF_REQUIRE_SHARED_DATA("tf-bundles/saved_model_half_plus_two_mkl");
  auto b = TfBundle::Open(shared_dir + "/tf-bundles/saved_model_half_plus_two_mkl/variables");
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_THAT(Names(*b), ElementsAre("a", "b", "c", "conv2d/bias", "conv2d/kernel", "conv2d_1/bias",
                                     "conv2d_1/kernel", "conv2d_2/bias", "conv2d_2/kernel"));
  for (const char* k : {"conv2d/kernel", "conv2d_1/kernel", "conv2d_2/kernel"}) {
    ASSERT_NE(b->Find(k), nullptr);
    EXPECT_EQ(b->Find(k)->shape, (std::vector<int64_t>{1, 1, 1, 1})) << k;
    auto v = b->ReadFloat(k);
    ASSERT_TRUE(v.ok()) << v.message();
    EXPECT_EQ(v->size(), 1u);
  }
  for (const char* k : {"conv2d/bias", "conv2d_1/bias", "conv2d_2/bias"}) {
    ASSERT_NE(b->Find(k), nullptr);
    EXPECT_EQ(b->Find(k)->shape, (std::vector<int64_t>{1})) << k;
  }
  EXPECT_EQ(Scalar(*b, "a"), 0.5f);
  EXPECT_EQ(Scalar(*b, "b"), 2.0f);
  EXPECT_EQ(Scalar(*b, "c"), 3.0f);
}

TEST(TfBundleRealTest, Tf2CpuListsStringAndRefusesToReadItAsFloat) {
  DLF_REQUIRE_SHARED_DATA("tf-bundles/saved_model_half_plus_two_tf2_cpu");
  auto b = TfBundle::Open(shared_dir + "/tf-bundles/saved_model_half_plus_two_tf2_cpu/variables");
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_THAT(Names(*b),
              ElementsAre("_CHECKPOINTABLE_OBJECT_GRAPH", "a/.ATTRIBUTES/VARIABLE_VALUE",
                          "b/.ATTRIBUTES/VARIABLE_VALUE", "c/.ATTRIBUTES/VARIABLE_VALUE"));
  EXPECT_GT(b->index_stats().num_snappy_blocks, 0);
  const TfTensorInfo* g = b->Find("_CHECKPOINTABLE_OBJECT_GRAPH");
  ASSERT_NE(g, nullptr);
  EXPECT_EQ(TfDataTypeName(g->dtype), "DT_STRING");
  EXPECT_TRUE(g->shape.empty());
  auto f = b->ReadFloat("_CHECKPOINTABLE_OBJECT_GRAPH");
  ASSERT_FALSE(f.ok());
  EXPECT_THAT(f.message(), HasSubstr("DT_STRING"));
  EXPECT_THAT(f.message(), HasSubstr("unsupported"));
  // Its bytes still pass the stored CRC (string layout: varint64 lengths, fixed32 masked CRC
  // of the lengths, bytes; a scalar here, so one length). Check the layout independently.
  auto raw = b->ReadRaw("_CHECKPOINTABLE_OBJECT_GRAPH");
  ASSERT_TRUE(raw.ok()) << raw.message();
  ASSERT_GT(raw->size(), 6u);
  uint64_t len = 0;
  size_t pos = 0;
  for (int shift = 0;; shift += 7) {
    const unsigned char byte = (*raw)[pos++];
    len |= uint64_t(byte & 0x7f) << shift;
    if (!(byte & 0x80)) break;
  }
  EXPECT_EQ(raw->size(), pos + 4 + len);
  const uint32_t len32 = static_cast<uint32_t>(len);
  uint32_t stored_len_crc = 0;
  std::memcpy(&stored_len_crc, raw->data() + pos, 4);
  EXPECT_EQ(stored_len_crc, tfformat::MaskCrc32c(tfformat::Crc32c(&len32, 4)));
  EXPECT_EQ(Scalar(*b, "a/.ATTRIBUTES/VARIABLE_VALUE"), 0.5f);
  EXPECT_EQ(Scalar(*b, "b/.ATTRIBUTES/VARIABLE_VALUE"), 2.0f);
  EXPECT_EQ(Scalar(*b, "c/.ATTRIBUTES/VARIABLE_VALUE"), 3.0f);
}

TEST(TfBundleRealTest, Counter) {
  DLF_REQUIRE_SHARED_DATA("tf-bundles/saved_model_counter");
  auto b = TfBundle::Open(shared_dir + "/tf-bundles/saved_model_counter/variables");
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_THAT(Names(*b), ElementsAre("counter"));
  EXPECT_EQ(Scalar(*b, "counter"), 0.0f);
}

TEST(TfBundleRealTest, StoredCrcsMatchTheDataBytes) {
  DLF_REQUIRE_SHARED_DATA("tf-bundles");
  for (const char* name : {"saved_model_half_plus_two_gpu", "saved_model_half_plus_two_cpu",
                           "saved_model_half_plus_two_mkl", "saved_model_half_plus_two_tf2_cpu",
                           "saved_model_counter"}) {
    const std::string prefix = shared_dir + "/tf-bundles/" + name + "/variables";
    auto b = TfBundle::Open(prefix);
    ASSERT_TRUE(b.ok()) << b.message();
    const std::string data = ReadAll(prefix + ".data-00000-of-00001");
    for (const auto& t : b->tensors()) {
      if (t.dtype == 7) continue;  // DT_STRING: CRC over a different layout, see below
      ASSERT_LE(static_cast<size_t>(t.offset + t.size), data.size()) << t.name;
      const uint32_t crc = tfformat::Crc32c(data.data() + t.offset, static_cast<size_t>(t.size));
      EXPECT_EQ(tfformat::MaskCrc32c(crc), t.masked_crc32c) << name << " " << t.name;
    }
  }
}

// --- Corrupted copies ---
TEST(TfBundleCorruptTest, TruncatedIndexIsRejected) {
  DLF_REQUIRE_SHARED_DATA("tf-bundles/saved_model_half_plus_two_gpu");
  const std::string prefix =
      CopyBundle(shared_dir + "/tf-bundles/saved_model_half_plus_two_gpu", "tftrunc");
  const std::string orig = ReadAll(prefix + ".index");

  WriteAll(prefix + ".index", orig.substr(0, orig.size() - 10));  // footer cut
  auto b = TfBundle::Open(prefix);
  ASSERT_FALSE(b.ok());
  EXPECT_THAT(b.message(), HasSubstr(prefix + ".index"));
  EXPECT_THAT(b.message(), HasSubstr("magic"));

  WriteAll(prefix + ".index", orig.substr(0, 30));
  b = TfBundle::Open(prefix);
  ASSERT_FALSE(b.ok());
  EXPECT_THAT(b.message(), HasSubstr("truncated"));

  // Blocks cut out, footer kept: the handles point past the remaining data.
  WriteAll(prefix + ".index", orig.substr(0, 20) + orig.substr(orig.size() - 48));
  b = TfBundle::Open(prefix);
  ASSERT_FALSE(b.ok());
  EXPECT_THAT(b.message(), HasSubstr("beyond"));

  WriteAll(prefix + ".index", "");
  b = TfBundle::Open(prefix);
  ASSERT_FALSE(b.ok());
  EXPECT_THAT(b.message(), HasSubstr("truncated"));
}

TEST(TfBundleCorruptTest, FlippedDataByteFailsTheTensorCrc) {
  DLF_REQUIRE_SHARED_DATA("tf-bundles/saved_model_half_plus_two_gpu");
  const std::string prefix =
      CopyBundle(shared_dir + "/tf-bundles/saved_model_half_plus_two_gpu", "tfflip");
  auto b0 = TfBundle::Open(prefix);
  ASSERT_TRUE(b0.ok()) << b0.message();
  const TfTensorInfo* t = b0->Find("b");
  ASSERT_NE(t, nullptr);
  std::string data = ReadAll(prefix + ".data-00000-of-00001");
  data[t->offset + 1] ^= 0x10;
  WriteAll(prefix + ".data-00000-of-00001", data);

  auto b = TfBundle::Open(prefix);  // the index is intact
  ASSERT_TRUE(b.ok()) << b.message();
  auto v = b->ReadFloat("b");
  ASSERT_FALSE(v.ok());
  EXPECT_THAT(v.message(), HasSubstr("CRC mismatch"));
  EXPECT_THAT(v.message(), HasSubstr(prefix + ".data-00000-of-00001"));
  EXPECT_THAT(v.message(), HasSubstr("'b'"));
  EXPECT_EQ(Scalar(*b, "a"), 0.5f);  // other tensors still read
}

TEST(TfBundleCorruptTest, WrongBlockCrcIsRejected) {
  DLF_REQUIRE_SHARED_DATA("tf-bundles/saved_model_half_plus_two_cpu");
  for (const char* which : {"saved_model_half_plus_two_gpu", "saved_model_half_plus_two_cpu"}) {
    const std::string prefix = CopyBundle(shared_dir + "/tf-bundles/" + which, "tfcrc");
    std::string idx = ReadAll(prefix + ".index");
    // Blocks are laid out data..., metaindex, index, footer: the index block's stored CRC
    // ends right before the 48-byte footer.
    std::string bad = idx;
    bad[idx.size() - 48 - 1] ^= 0x01;  // last byte of the index block's stored CRC
    WriteAll(prefix + ".index", bad);
    auto b = TfBundle::Open(prefix);
    ASSERT_FALSE(b.ok()) << which;
    EXPECT_THAT(b.message(), HasSubstr("CRC mismatch in index block"));
    EXPECT_THAT(b.message(), HasSubstr(prefix + ".index"));

    bad = idx;
    bad[3] ^= 0x40;  // inside the first data block's contents
    WriteAll(prefix + ".index", bad);
    b = TfBundle::Open(prefix);
    ASSERT_FALSE(b.ok()) << which;
    EXPECT_THAT(b.message(), HasSubstr("CRC mismatch in data block #0"));
  }
}

TEST(TfBundleCorruptTest, MissingOrTruncatedShardIsRejected) {
  DLF_REQUIRE_SHARED_DATA("tf-bundles/saved_model_half_plus_two_gpu");
  const std::string prefix =
      CopyBundle(shared_dir + "/tf-bundles/saved_model_half_plus_two_gpu", "tfshard");
  const std::string data = ReadAll(prefix + ".data-00000-of-00001");
  WriteAll(prefix + ".data-00000-of-00001", data.substr(0, data.size() - 2));
  auto b = TfBundle::Open(prefix);
  ASSERT_FALSE(b.ok());
  EXPECT_THAT(b.message(), HasSubstr("beyond the end of the shard"));
  fs::remove(prefix + ".data-00000-of-00001");
  b = TfBundle::Open(prefix);
  ASSERT_FALSE(b.ok());
  EXPECT_THAT(b.message(), HasSubstr("data shard missing"));
  b = TfBundle::Open(prefix + "_nonexistent");
  ASSERT_FALSE(b.ok());
  EXPECT_THAT(b.message(), HasSubstr("_nonexistent.index"));
}

// --- Bundles from the test-only writer ---
TEST(TfBundleWrittenTest, ManyTensorsAcrossBlocksRoundTrip) {
  for (bool snappy : {false, true}) {
    const std::string dir = dlf::testing::MakeTempDir("tfwrite");
    std::vector<dlf::testing::FakeTensor> ts;
    for (int i = 0; i < 40; ++i) {
      const std::vector<int64_t> shape = {2, 3, i % 5 + 1};
      std::vector<float> v(static_cast<size_t>(6 * (i % 5 + 1)));
      for (size_t k = 0; k < v.size(); ++k)
        v[k] = static_cast<float>(i) * 100.f + static_cast<float>(k) * 0.25f;
      ts.push_back(dlf::testing::FloatTensor(
          "model/scope_" + std::to_string(i % 7) + "/layer" + std::to_string(i), shape, v));
    }
    dlf::testing::FakeTensor step;
    step.name = "train/global_step";
    step.dtype = 9;  // DT_INT64
    step.bytes = std::string("\x07\0\0\0\0\0\0\0", 8);
    ts.push_back(step);
    dlf::testing::BundleWriterOptions opt;
    opt.snappy = snappy;
    opt.entries_per_block = 7;
    opt.restart_interval = 3;
    ASSERT_TRUE(dlf::testing::WriteTestBundle(dir + "/ckpt", ts, opt));
    auto b = TfBundle::Open(dir + "/ckpt");
    ASSERT_TRUE(b.ok()) << b.message();
    EXPECT_EQ(b->tensors().size(), 41u);
    EXPECT_EQ(b->index_stats().num_data_blocks, 6);  // 42 entries incl. the header / 7
    EXPECT_EQ(b->index_stats().num_snappy_blocks, snappy ? 8 : 0);
    for (int i = 0; i < 40; ++i) {
      const std::string name =
          "model/scope_" + std::to_string(i % 7) + "/layer" + std::to_string(i);
      const TfTensorInfo* t = b->Find(name);
      ASSERT_NE(t, nullptr) << name;
      EXPECT_EQ(t->shape, (std::vector<int64_t>{2, 3, i % 5 + 1}));
      auto v = b->ReadFloat(name);
      ASSERT_TRUE(v.ok()) << v.message();
      ASSERT_EQ(v->size(), static_cast<size_t>(6 * (i % 5 + 1)));
      EXPECT_EQ((*v)[0], static_cast<float>(i) * 100.f);
      EXPECT_EQ(v->back(),
                static_cast<float>(i) * 100.f + static_cast<float>(v->size() - 1) * 0.25f);
    }
    const TfTensorInfo* s = b->Find("train/global_step");
    ASSERT_NE(s, nullptr);
    EXPECT_EQ(TfDataTypeName(s->dtype), "DT_INT64");
    auto f = b->ReadFloat("train/global_step");
    ASSERT_FALSE(f.ok());
    EXPECT_THAT(f.message(), HasSubstr("unsupported"));
    EXPECT_FALSE(b->ReadFloat("no/such/tensor").ok());
  }
}

TEST(TfBundleWrittenTest, ThreeShards) {
  const std::string dir = dlf::testing::MakeTempDir("tfshards");
  std::vector<dlf::testing::FakeTensor> ts;
  for (int i = 0; i < 7; ++i)
    ts.push_back(dlf::testing::FloatTensor("t" + std::to_string(i), {2}, {float(i), -float(i)}));
  dlf::testing::BundleWriterOptions opt;
  opt.num_shards = 3;
  ASSERT_TRUE(dlf::testing::WriteTestBundle(dir + "/ckpt", ts, opt));
  ASSERT_TRUE(fs::exists(dir + "/ckpt.data-00002-of-00003"));
  auto b = TfBundle::Open(dir + "/ckpt");
  ASSERT_TRUE(b.ok()) << b.message();
  EXPECT_EQ(b->num_shards(), 3);
  for (int i = 0; i < 7; ++i) {
    const std::string name = "t" + std::to_string(i);
    EXPECT_EQ(b->Find(name)->shard_id, i % 3) << name;
    auto v = b->ReadFloat(name);
    ASSERT_TRUE(v.ok()) << v.message();
    EXPECT_THAT(*v, ElementsAre(float(i), -float(i)));
  }
  fs::remove(dir + "/ckpt.data-00001-of-00003");
  auto missing = TfBundle::Open(dir + "/ckpt");
  ASSERT_FALSE(missing.ok());
  EXPECT_THAT(missing.message(), HasSubstr("ckpt.data-00001-of-00003"));
}

TEST(TfBundleTableTest, RejectsUnknownCompressionTypeAndBadRestarts) {
  // Hand-built one-block table: entries "" -> "x", then footer. Type byte 2 with a valid CRC.
  using namespace dlf::testing::bundle_writer_detail;
  const std::string block = BuildBlock({{"", "x"}, {"k", "v"}}, 1);
  for (int variant = 0; variant < 2; ++variant) {
    std::string contents = block;
    if (variant == 1)
      contents[contents.size() - 8] = 5;  // second restart offset -> not an entry start
    std::string file = contents;
    const char type = variant == 0 ? 2 : 0;
    uint32_t crc =
        tfformat::Crc32cExtend(tfformat::Crc32c(contents.data(), contents.size()), &type, 1);
    file.push_back(type);
    PutFixed32(&file, tfformat::MaskCrc32c(crc));
    std::string footer;
    PutVarint(&footer, 0);
    PutVarint(&footer, contents.size());
    PutVarint(&footer, 0);
    PutVarint(&footer, contents.size());
    footer.resize(40, '\0');
    PutFixed32(&footer, 0x8b80fb57u);
    PutFixed32(&footer, 0xdb477524u);
    file += footer;
    std::vector<unsigned char> bytes(file.begin(), file.end());
    auto r = tfformat::ParseTable(bytes, "hand.index", nullptr);
    ASSERT_FALSE(r.ok());
    EXPECT_THAT(r.message(), HasSubstr("hand.index"));
    EXPECT_THAT(r.message(),
                HasSubstr(variant == 0 ? "unknown compression type 2" : "restart offset"));
  }
}

}  // namespace
}  // namespace dlf::network
