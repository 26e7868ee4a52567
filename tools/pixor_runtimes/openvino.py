"""OpenVINO's CPU plugin (the `openvino` package), held to float32: its default on CPUs
with AVX-512 BF16 or AMX is bfloat16. Its CPU plugin has no float64 and computes such
tensors in float32 (tools/check_self_contained.py measures what that changes)."""

import openvino

FLOAT64 = False


def open_model(model, threads):
    core = openvino.Core()
    compiled = core.compile_model(
        core.read_model(model),
        "CPU",
        {"INFERENCE_PRECISION_HINT": "f32", "INFERENCE_NUM_THREADS": threads},
    )
    request = compiled.create_infer_request()
    outputs = compiled.outputs

    def run(feeds):
        result = request.infer(feeds)
        return {o.get_any_name(): result[o].copy() for o in outputs}

    return run
