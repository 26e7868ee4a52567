"""Training tool for the PIXOR graph the builder exports (see tools/train.py).

Modules: targets (the training targets, kept equal to crates/pixor-runtime/src/encode.rs by
a cargo test), frames (KITTI-format scenes, augmentation, voxelization), network (the
exported ONNX graph as a trainable torch module, weights back under the ONNX names),
losses (focal loss and smooth L1), checkpoint (resumable state, loss curve).
"""
