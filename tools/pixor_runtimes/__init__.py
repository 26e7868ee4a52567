"""ONNX runtimes behind one interface, for checking PIXOR exports against more than one.

An adapter is one module, named after the runtime, that defines

    open_model(model: bytes, threads: int) -> run
    run(feeds: dict[str, numpy.ndarray]) -> dict[str, numpy.ndarray]
    FLOAT64: bool   (optional, default True)

`open_model` compiles the ONNX model with the runtime's CPU device in float32 (no
reduced precision, whatever the CPU offers); `run` maps each graph input's name to its
array and returns every graph output by name, as numpy arrays of the graph's types.
`FLOAT64 = False` says the runtime computes float64 tensors in float32, which the
checks then allow for in the one place the contract uses float64 (the mean
reflectance). Adding a runtime is adding such a module, here (and its PyPI package to
tools/requirements.txt) or in a folder of one's own (`pixor verify --adapters DIR`,
`tools/run_model.py --adapters DIR`); `pixor verify --reference NAME` and
tools/check_self_contained.py find it by name through `adapter(NAME)`.

`expose` adds inner tensors of a graph (the BEV tensor of a self-contained export, the
`cls` and `reg` maps under its decoder) to its outputs, so that every stage of one run
can be compared.
"""

import importlib
import json

METADATA_KEY = "pixor.config"
STAGES_KEY = "pixor.stages"
# The adapters this package holds.
RUNTIMES = ("onnxruntime", "openvino")


def add_adapters(folder):
    """Makes the adapter modules of `folder` (one `<runtime>.py` each) findable by name."""
    __path__.append(str(folder))


def adapter(name):
    """The adapter module of runtime `name`; ValueError naming the known ones otherwise."""
    if not name.isidentifier():
        raise ValueError(f"{name!r} is not a runtime adapter's name")
    try:
        return importlib.import_module(f"{__name__}.{name}")
    except ModuleNotFoundError as e:
        if e.name != f"{__name__}.{name}":
            raise  # the adapter is there; the runtime's own package is not
        raise ValueError(f"no adapter for runtime {name!r} (bundled: {', '.join(RUNTIMES)})") from None


def computes_float64(module):
    """Whether the adapter's runtime computes float64 tensors in float64."""
    return bool(getattr(module, "FLOAT64", True))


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
