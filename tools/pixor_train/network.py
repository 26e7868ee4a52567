"""The exported ONNX graph as a trainable torch module (onnx2torch), and its weights back
under the ONNX initializer names, which are the names `pixor export --weights` takes."""

import json
import os

import numpy as np
import onnx
import onnx2torch
import torch
from onnx import numpy_helper
from safetensors.torch import save_file

CONFIG_KEY = "pixor.config"
# Metadata keys crates/pixor-builder/src/weights.rs reads from a weights file.
META_TARGET_MEAN, META_TARGET_STD = "pixor.target_mean", "pixor.target_std"
BATCH_COUNTER = "num_batches_tracked"


def model_config(model):
    for prop in model.metadata_props:
        if prop.key == CONFIG_KEY:
            return json.loads(prop.value)
    raise SystemExit(f"train: the model has no metadata key {CONFIG_KEY!r}")


def onnx_name(torch_key):
    """onnx2torch names a node's module after the node with '.' replaced by '/'."""
    module, param = torch_key.rsplit(".", 1)
    return module.replace("/", ".") + "." + param


class TrainableGraph:
    """The graph's torch module, with the score Sigmoid replaced by the identity so that the
    loss takes logits; `onnx_state()` gives the weights under their ONNX names."""

    def __init__(self, onnx_path):
        model = onnx.load(onnx_path)
        self.config = model_config(model)
        self.module = onnx2torch.convert(model)
        initializers = {i.name: numpy_helper.to_array(i) for i in model.graph.initializer}
        self.names = {k: onnx_name(k) for k in self.module.state_dict() if not k.endswith(BATCH_COUNTER)}
        state = self.module.state_dict()
        mapped = set(self.names.values())
        missing, extra = sorted(set(initializers) - mapped), sorted(mapped - set(initializers))
        if missing or extra:
            raise SystemExit(f"train: onnx2torch name mapping does not cover the graph: missing {missing[:5]}, extra {extra[:5]}")
        for key, name in self.names.items():
            if not np.array_equal(state[key].numpy(), initializers[name]):
                raise SystemExit(f"train: {name} differs after conversion")
        sigmoids = [n.name for n in model.graph.node if n.op_type == "Sigmoid" and list(n.output) == ["cls"]]
        if len(sigmoids) != 1:
            raise SystemExit(f"train: expected one Sigmoid producing 'cls', found {sigmoids}")
        self.module._modules[sigmoids[0].replace(".", "/")] = torch.nn.Identity()
        sigmoid = next(n for n in model.graph.node if n.name == sigmoids[0])
        self.score_head = next(n for n in model.graph.node if sigmoid.input[0] in n.output)

    def set_score_prior(self, prior):
        """Focal-loss initialization (Lin et al.): the score head's bias gives every cell `prior`."""
        bias_key = self.score_head.name.replace(".", "/") + ".bias"
        with torch.no_grad():
            self.module.state_dict()[bias_key].fill_(-np.log((1.0 - prior) / prior))

    def onnx_state(self):
        state = self.module.state_dict()
        return {name: state[key].detach().to("cpu", torch.float32).contiguous() for key, name in self.names.items()}

    def save_weights(self, path, target_mean, target_std):
        metadata = {META_TARGET_MEAN: json.dumps([float(v) for v in target_mean]),
                    META_TARGET_STD: json.dumps([float(v) for v in target_std])}
        tmp = f"{path}.tmp"
        save_file(self.onnx_state(), tmp, metadata=metadata)
        os.replace(tmp, path)
