#!/usr/bin/env python3
"""PyTorch statement of the philip-huang/PIXOR network; writes the PyTorch-parity bundle.

What it does
------------
1. States the network of philip-huang/PIXOR (`srcs/model.py`, `use_bn=True`) as an
   `nn.Module`, from its description: a stem of two 3x3 conv -> BN -> ReLU (32, 32),
   four stages of bottleneck units (3, 6, 6, 3 units; widths 24, 48, 64, 96, expansion
   4; the stride-2 unit opening each stage puts its stride on the 3x3 conv and has a 1x1
   stride-2 conv + BN shortcut), 1x1 lateral convs with bias on the last three stages
   (196, 128, 96 channels), two 3x3 stride-2 transposed convs with bias adding into the
   laterals, and a header of four 3x3 conv -> BN (no ReLU) feeding a 3x3 score head
   (sigmoid) and a 3x3 six-channel geometry head.
2. Asserts that its `state_dict()` has exactly the keys, order and shapes of
   `../shared/reference/philip-huang-pixor-state-dict.tsv` (398 entries).
3. Gives it seeded random weights and BatchNorm statistics: conv weights He-normal,
   conv biases in [-0.1, 0.1], BN gamma in [0.5, 1.5] ([0.2, 0.6] for the last BN of
   each residual branch), beta ~ N(0, 0.2), and running mean/var drawn around the
   statistics of each BN's own input on the bundle's input (mean + 0.3 std N(0, 1),
   var x [0.5, 2]), so that every layer shifts and scales what it sees and the
   activations stay O(1) through all 18 residual units instead of saturating the sigmoid.
4. Runs it in eval mode, float32 on the CPU, on a fixed sparse input (1, 36, 64, 60):
   about 3% of the 35 height-slice cells set to 1, and a reflectance in [0, 1) in
   the last channel where a column is occupied.
5. Writes into `tests/golden/`:
   - `pixor-ph-torch.safetensors`: the state dict via `safetensors.torch.save_file`
     (float32, with the int64 `num_batches_tracked` torch keeps);
   - `pixor-ph-torch.npz` (`numpy.savez_compressed`): `bev`, and torch's `cls`
     (1, 1, 16, 15) and `reg` (1, 6, 16, 15), float32.
   `crates/pixor-cli/tests/pytorch_parity.rs` exports these weights with `pixor export`
   on `tests/golden/pixor-ph-torch.toml` (the pixor-ph-kitti profile at a 6.4 m x 6.0 m
   ROI) and compares tract's outputs with torch's.

The input size is chosen so that the transposed convs need the same output_padding as
philip-huang's full 800 x 700 KITTI network (deconv1: (1, 1); deconv2: (1, 0)), which
this script asserts: the small network is that network's layers, only on fewer cells.

Left out, on purpose: philip-huang's `PIXOR.forward` multiplies the score map by a fixed
camera field-of-view mask (`maskFOV_on_BEV`, 88 degrees, not part of the state dict)
and concatenates cls and reg into one tensor; both are post-network steps, and the
exported ONNX stops at the heads.

Regenerate (from the repository root; torch is not needed by the tests):
    python3 -m venv /tmp/torch-venv
    /tmp/torch-venv/bin/pip install -r tools/requirements-torch.txt
    /tmp/torch-venv/bin/python tools/torch_pixor_ph.py
"""
import argparse
import ast
import pathlib

import numpy as np
import torch
from safetensors.torch import save_file
from torch import nn

ROOT = pathlib.Path(__file__).resolve().parent.parent
REFERENCE_TSV = ROOT.parent / "shared/reference/philip-huang-pixor-state-dict.tsv"
OUT_DIR = ROOT / "tests/golden"

# Input: 35 height slices (z in [-2.5, 1.0) at 0.1 m) + mean reflectance, on a grid of
# 64 rows (y) x 60 columns (x); philip-huang's KITTI grid is 800 x 700.
INPUT_CHANNELS = 36
INPUT_HW = (64, 60)
KITTI_HW = (800, 700)
# philip-huang's hard-coded output_padding for its KITTI grid (label width 175).
KITTI_OUTPUT_PADDING = {"deconv1": (1, 1), "deconv2": (1, 0)}
WEIGHT_SEED = 2018
INPUT_SEED = 2019
OCCUPANCY = 0.03
BN_EPSILON = 1e-5  # torch's BatchNorm2d default, written out because it is the contract


def conv3x3(c_in, c_out, stride=1, bias=False):
    return nn.Conv2d(c_in, c_out, kernel_size=3, stride=stride, padding=1, bias=bias)


def bn(c):
    return nn.BatchNorm2d(c, eps=BN_EPSILON)


class Bottleneck(nn.Module):
    """1x1 -> 3x3 (stride here) -> 1x1 x4, each with BN; ReLU after the residual sum."""

    expansion = 4

    def __init__(self, c_in, mid, stride):
        super().__init__()
        out = mid * self.expansion
        self.conv1 = nn.Conv2d(c_in, mid, kernel_size=1, bias=False)
        self.bn1 = bn(mid)
        self.conv2 = conv3x3(mid, mid, stride=stride)
        self.bn2 = bn(mid)
        self.conv3 = nn.Conv2d(mid, out, kernel_size=1, bias=False)
        self.bn3 = bn(out)
        self.downsample = None
        if stride != 1 or c_in != out:
            self.downsample = nn.Sequential(nn.Conv2d(c_in, out, kernel_size=1, stride=stride, bias=False), bn(out))

    def forward(self, x):
        h = torch.relu(self.bn1(self.conv1(x)))
        h = torch.relu(self.bn2(self.conv2(h)))
        h = self.bn3(self.conv3(h))
        shortcut = x if self.downsample is None else self.downsample(x)
        return torch.relu(shortcut + h)


def stage_size(n, stages):
    """Side length after `stages` 3x3 stride-2 pad-1 convs (each gives ceil(n / 2))."""
    for _ in range(stages):
        n = (n + 2 - 3) // 2 + 1
    return n


def output_padding(n_in, target):
    """The output_padding a k3 s2 p1 transposed conv needs to go from n_in to target."""
    op = target - ((n_in - 1) * 2 - 2 + 3)
    assert 0 <= op < 2, f"{n_in} -> {target} is not reachable"
    return op


def deconv_output_paddings(hw):
    """output_padding of (deconv1, deconv2) on an input grid hw: the stage-3/4/5 maps
    are at strides 4, 8, 16 (the stem keeps the size; each stage halves it)."""
    c3, c4, c5 = ([stage_size(n, s) for n in hw] for s in (2, 3, 4))
    return (
        tuple(output_padding(a, b) for a, b in zip(c5, c4)),
        tuple(output_padding(a, b) for a, b in zip(c4, c3)),
    )


class Backbone(nn.Module):
    def __init__(self, input_hw, units=(3, 6, 6, 3), widths=(24, 48, 64, 96)):
        super().__init__()
        # Registration order is the reference state dict's: both stem convs, then both BNs.
        self.conv1 = conv3x3(INPUT_CHANNELS, 32)
        self.conv2 = conv3x3(32, 32)
        self.bn1 = bn(32)
        self.bn2 = bn(32)
        c = 32
        for stage, (n, mid) in enumerate(zip(units, widths), start=2):
            blocks = []
            for i in range(n):
                blocks.append(Bottleneck(c, mid, stride=2 if i == 0 else 1))
                c = mid * Bottleneck.expansion
            setattr(self, f"block{stage}", nn.Sequential(*blocks))
        self.latlayer1 = nn.Conv2d(384, 196, kernel_size=1)
        self.latlayer2 = nn.Conv2d(256, 128, kernel_size=1)
        self.latlayer3 = nn.Conv2d(192, 96, kernel_size=1)
        op1, op2 = deconv_output_paddings(input_hw)
        self.deconv1 = nn.ConvTranspose2d(196, 128, kernel_size=3, stride=2, padding=1, output_padding=op1)
        self.deconv2 = nn.ConvTranspose2d(128, 96, kernel_size=3, stride=2, padding=1, output_padding=op2)

    def forward(self, x):
        x = torch.relu(self.bn1(self.conv1(x)))
        c1 = torch.relu(self.bn2(self.conv2(x)))
        c2 = self.block2(c1)
        c3 = self.block3(c2)
        c4 = self.block4(c3)
        c5 = self.block5(c4)
        p5 = self.latlayer2(c4) + self.deconv1(self.latlayer1(c5))
        return self.latlayer3(c3) + self.deconv2(p5)


class Header(nn.Module):
    def __init__(self, channels=96):
        super().__init__()
        for i in range(1, 5):
            setattr(self, f"conv{i}", conv3x3(channels, channels))
            setattr(self, f"bn{i}", bn(channels))
        self.clshead = conv3x3(channels, 1, bias=True)
        self.reghead = conv3x3(channels, 6, bias=True)

    def forward(self, x):
        for i in range(1, 5):
            x = getattr(self, f"bn{i}")(getattr(self, f"conv{i}")(x))
        return torch.sigmoid(self.clshead(x)), self.reghead(x)


class PixorPH(nn.Module):
    """The network of philip-huang/PIXOR: (1, 36, H, W) -> cls (1, 1, H/4, W/4), reg (1, 6, H/4, W/4)."""

    def __init__(self, input_hw):
        super().__init__()
        self.backbone = Backbone(input_hw)
        self.header = Header()

    def forward(self, x):
        return self.header(self.backbone(x))


def read_reference(path):
    entries = []
    for line in path.read_text().splitlines():
        if line.strip():
            name, shape = line.split("\t")
            entries.append((name, list(ast.literal_eval(shape))))
    return entries


def assert_matches_reference(model, path):
    ours = [(k, list(v.shape)) for k, v in model.state_dict().items()]
    reference = read_reference(path)
    assert len(reference) == 398, f"{path}: {len(reference)} entries, expected 398"
    def as_set(entries):
        return {(k, tuple(s)) for k, s in entries}

    missing, extra = sorted(as_set(reference) - as_set(ours)), sorted(as_set(ours) - as_set(reference))
    assert not missing and not extra, f"state dict differs from {path}: missing {missing[:5]}, extra {extra[:5]}"
    assert ours == reference, f"same entries as {path} but in another order"


def random_input(rng, hw):
    h, w = hw
    bev = (rng.random((1, INPUT_CHANNELS, h, w)) < OCCUPANCY).astype(np.float32)
    bev[0, -1] = 0.0
    occupied = bev[0, :-1].max(axis=0) > 0
    bev[0, -1] = np.where(occupied, rng.random((h, w)), 0.0).astype(np.float32)
    return bev


def randomize(model, bev, gen):
    """Random conv weights/biases and BN parameters, then BN statistics drawn around
    what each BN sees on `bev` with everything before it already randomized."""
    for m in model.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            c_in, kernel = m.weight.shape[1 if isinstance(m, nn.Conv2d) else 0], m.weight[0, 0].numel()
            # A stride-2 transposed conv sums about a quarter of its kernel taps per output.
            fan_in = c_in * kernel // (4 if isinstance(m, nn.ConvTranspose2d) else 1)
            m.weight.copy_(torch.randn(m.weight.shape, generator=gen) * (2.0 / fan_in) ** 0.5)
            if m.bias is not None:
                m.bias.copy_((torch.rand(m.bias.shape, generator=gen) - 0.5) * 0.2)
        elif isinstance(m, nn.BatchNorm2d):
            m.weight.copy_(0.5 + torch.rand(m.weight.shape, generator=gen))
            m.bias.copy_(torch.randn(m.bias.shape, generator=gen) * 0.2)
    # The residual branch's last BN smaller, as in trained ResNets (and zero-init-residual
    # starts): with gamma ~ 1 each of the 18 units multiplies float32 rounding by ~1.4 and
    # the reference itself carries 2e-4 of error; with [0.2, 0.6] every branch still adds
    # a third or so of the trunk's magnitude.
    for m in model.modules():
        if isinstance(m, Bottleneck):
            m.bn3.weight.copy_(0.2 + 0.4 * torch.rand(m.bn3.weight.shape, generator=gen))

    def draw_stats(module, inputs):
        x = inputs[0]
        mean, var = x.mean(dim=(0, 2, 3)), x.var(dim=(0, 2, 3))
        std = var.sqrt()
        module.running_mean.copy_(mean + 0.3 * std * torch.randn(mean.shape, generator=gen))
        # Floor: a channel that is constant on this input still gets a sane variance.
        module.running_var.copy_(var.clamp_min(1e-2) * (0.5 + 1.5 * torch.rand(var.shape, generator=gen)))

    model.eval()
    hooks = [m.register_forward_pre_hook(draw_stats) for m in model.modules() if isinstance(m, nn.BatchNorm2d)]
    model(torch.from_numpy(bev))
    for h in hooks:
        h.remove()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", type=pathlib.Path, default=REFERENCE_TSV)
    ap.add_argument("--out-dir", type=pathlib.Path, default=OUT_DIR)
    args = ap.parse_args()
    torch.set_num_threads(1)

    for name, hw in (("KITTI", KITTI_HW), ("bundle", INPUT_HW)):
        got = dict(zip(("deconv1", "deconv2"), deconv_output_paddings(hw)))
        assert got == KITTI_OUTPUT_PADDING, f"{name} grid {hw}: {got}, philip-huang has {KITTI_OUTPUT_PADDING}"

    torch.manual_seed(WEIGHT_SEED)
    model = PixorPH(INPUT_HW)
    assert_matches_reference(model, args.reference)
    bev = random_input(np.random.default_rng(INPUT_SEED), INPUT_HW)
    with torch.no_grad():
        randomize(model, bev, torch.Generator().manual_seed(WEIGHT_SEED))
        model.eval()
        cls, reg = model(torch.from_numpy(bev))
        cls64, reg64 = model.double()(torch.from_numpy(bev).double())
        model.float()
    h, w = INPUT_HW
    assert cls.shape == (1, 1, h // 4, w // 4) and reg.shape == (1, 6, h // 4, w // 4), (cls.shape, reg.shape)
    cls, reg = cls.numpy(), reg.numpy()

    args.out_dir.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().contiguous() for k, v in model.state_dict().items()}
    assert all(v.dtype in (torch.float32, torch.int64) for v in state.values())
    weights_path = args.out_dir / "pixor-ph-torch.safetensors"
    npz_path = args.out_dir / "pixor-ph-torch.npz"
    save_file(state, str(weights_path))
    np.savez_compressed(npz_path, bev=bev, cls=cls.astype(np.float32), reg=reg.astype(np.float32))

    def f32_error(a32, a64):
        return float(np.abs(a32.astype(np.float64) - a64.numpy()).max())

    print(f"torch {torch.__version__}: wrote {weights_path} ({weights_path.stat().st_size} bytes) and {npz_path}")
    for name, a32, a64 in (("cls", cls, cls64), ("reg", reg, reg64)):
        print(f"{name} {a32.shape} in [{a32.min():.4f}, {a32.max():.4f}], std {a32.std():.4f}; "
              f"max |float32 - float64| {f32_error(a32, a64):.3g}")


if __name__ == "__main__":
    main()
