#include <dlf/pipeline/demo_weights.h>

#include <dlf/network/safetensors.h>
#include <dlf/network/weights.h>

#include <random>

namespace dlf::pipeline {

Status WriteDemoWeights(const std::string& path, uint64_t seed, bool small) {
  network::Widths w;
  if (small) {
    w.pyramid = {4, 4, 6, 6, 8, 8};
    w.fusion_depth = 4;
    w.fusion_out = 6;
    w.estimator = {8, 6, 6, 4, 4};
    w.context = {6, 6, 6, 4, 4, 4};
  }
  network::SafeTensors st;
  st.metadata["dlf.format"] = "deeplidarflow-weights";
  st.metadata["dlf.format_version"] = "1";
  st.metadata["dlf.widths"] = w.ToJson();
  st.metadata["dlf.preprocessing"] = network::Preprocessing{}.ToJson();
  st.metadata["dlf.provenance"] = "random demo weights (dlf::pipeline::WriteDemoWeights, seed " +
                                  std::to_string(seed) + "); not a trained model";
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> kernel(-0.3f, 0.3f), bias(-0.05f, 0.05f);
  for (const network::TensorSpec& s : network::ExpectedTensors(w)) {
    network::TensorData t;
    t.dtype = "F32";
    t.shape = s.shape;
    t.values.resize(static_cast<size_t>(t.NumElements()));
    const bool is_bias = s.shape.size() == 1;
    for (float& v : t.values) v = is_bias ? bias(rng) : kernel(rng);
    st.tensors[s.name] = std::move(t);
  }
  return network::WriteSafeTensors(path, st);
}

}  // namespace dlf::pipeline
