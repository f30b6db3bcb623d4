#include "test3r/model/checkpoint.h"

#include <torch/torch.h>

#include <memory>
#include <utility>

namespace test3r::model {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// The autograd context stores IValues only: the segment travels in a capsule.
struct SegmentCapsule : torch::CustomClassHolder {
  explicit SegmentCapsule(Segment f) : fn(std::move(f)) {}
  Segment fn;
};

struct RecomputeInBackward : torch::autograd::Function<RecomputeInBackward> {
  static variable_list forward(AutogradContext* ctx, at::TensorList inputs,
                               c10::intrusive_ptr<SegmentCapsule> segment) {
    ctx->save_for_backward(inputs.vec());
    std::vector<at::Tensor> outputs;
    {
      at::AutoGradMode no_graph(false);
      outputs = segment->fn(inputs.vec());
    }
    ctx->saved_data["segment"] = c10::IValue::make_capsule(std::move(segment));
    return outputs;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const variable_list saved = ctx->get_saved_variables();
    const auto segment =
        c10::static_intrusive_pointer_cast<SegmentCapsule>(ctx->saved_data["segment"].toCapsule());
    std::vector<at::Tensor> inputs, wanted;
    std::vector<size_t> wanted_index;
    for (size_t i = 0; i < saved.size(); ++i) {
      const bool needs = saved[i].defined() && saved[i].requires_grad();
      inputs.push_back(needs ? saved[i].detach().requires_grad_(true) : saved[i]);
      if (needs) {
        wanted.push_back(inputs.back());
        wanted_index.push_back(i);
      }
    }
    variable_list grads(saved.size() + 1);  // the last is the capsule's (none)
    if (wanted.empty()) return grads;
    std::vector<at::Tensor> outputs;
    {
      at::AutoGradMode graph(true);
      outputs = segment->fn(inputs);
    }
    std::vector<at::Tensor> roots, root_grads;
    for (size_t i = 0; i < outputs.size() && i < grad_outputs.size(); ++i) {
      if (!outputs[i].requires_grad() || !grad_outputs[i].defined()) continue;
      roots.push_back(outputs[i]);
      root_grads.push_back(grad_outputs[i]);
    }
    if (roots.empty()) return grads;
    const variable_list input_grads = torch::autograd::grad(roots, wanted, root_grads,
                                                            /*retain_graph=*/false,
                                                            /*create_graph=*/false,
                                                            /*allow_unused=*/true);
    for (size_t k = 0; k < wanted_index.size(); ++k) grads[wanted_index[k]] = input_grads[k];
    return grads;
  }
};

}  // namespace

std::vector<at::Tensor> Checkpointed(const Segment& fn, const std::vector<at::Tensor>& inputs) {
  return RecomputeInBackward::apply(at::TensorList(inputs),
                                    c10::make_intrusive<SegmentCapsule>(fn));
}

}  // namespace test3r::model
