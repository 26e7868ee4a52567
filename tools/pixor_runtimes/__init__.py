"""ONNX runtimes behind one interface, for checking PIXOR exports against more than one.

An adapter is one module of this package, named after the runtime, that defines

    open_model(model: bytes, threads: int) -> run
    run(feeds: dict[str, numpy.ndarray]) -> dict[str, numpy.ndarray]

`open_model` compiles the ONNX model with the runtime's CPU device in float32 (no
reduced precision, whatever the CPU offers); `run` maps each graph input's name to its
array and returns every graph output by name, as numpy arrays of the graph's types.
Adding a runtime is adding such a module (and its PyPI package to
tools/requirements.txt); `pixor verify --reference NAME` and
tools/check_self_contained.py find it by name through `adapter(NAME)`.

`expose` adds inner tensors of a graph (the BEV tensor of a self-contained export, the
`cls` and `reg` maps under its decoder) to its outputs, so that every stage of one run
can be compared.
"""

import importlib
import json

METADATA_KEY = "pixor.config"
STAGES_KEY = "pixor.stages"
RUNTIMES = ("onnxruntime", "openvino")


def adapter(name):
    """The adapter module of runtime `name`; ValueError naming the known ones otherwise."""
    if name not in RUNTIMES:
        raise ValueError(f"unknown runtime {name!r} (adapters: {', '.join(RUNTIMES)})")
    return importlib.import_module(f"{__name__}.{name}")


def metadata(model_bytes):
    """The model's pixor.config (a dict) and its stages (a list of names)."""
    import onnx

    model = onnx.load_from_string(model_bytes)
    props = {p.key: p.value for p in model.metadata_props}
    if METADATA_KEY not in props:
        raise ValueError(f"no metadata_props key {METADATA_KEY!r}")
    stages = props.get(STAGES_KEY, "network").split(",")
    return json.loads(props[METADATA_KEY]), stages


def expose(model_bytes, names):
    """The model with the inner tensors `names` added to its outputs (types and shapes
    from ONNX shape inference); names already outputs are left as they are."""
    import onnx

    model = onnx.load_from_string(model_bytes)
    present = {o.name for o in model.graph.output}
    wanted = [n for n in names if n not in present]
    if not wanted:
        return model_bytes
    inferred = onnx.shape_inference.infer_shapes(model)
    infos = {v.name: v for v in inferred.graph.value_info}
    for name in wanted:
        if name not in infos:
            raise ValueError(f"the graph has no inner tensor {name!r} to expose")
        model.graph.output.append(infos[name])
    return model.SerializeToString()
