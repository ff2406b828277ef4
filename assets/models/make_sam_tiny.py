"""Writes a tiny SAM-interface model pair for testing the plumbing (not a real SAM).

Encoder: input `images` [1, 3, 1024, 1024] (resized to a 1024 longest side, normalised,
padded) -> `image_embeddings` [1, 1, 64, 64] (16x16 average of the channel mean).
Decoder: the common SAM/MobileSAM export's inputs `image_embeddings`, `point_coords`,
`point_labels`, `mask_input`, `has_mask_input`, `orig_im_size`; outputs `masks`
[1, 1, 256, 256] (low-resolution logits over the padded 1024 input: dark is positive)
and `iou_predictions` [1, 1]. (Full-size masks at orig_im_size need a Resize to a
size known only at run time, which tract cannot translate; stenoscope accepts both.)
Run: python make_sam_tiny.py (needs the `onnx` package).
"""
import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

here = __import__("os").path.dirname(__file__) or "."

enc = helper.make_graph(
    [
        helper.make_node("AveragePool", ["images"], ["pooled"], kernel_shape=[16, 16], strides=[16, 16]),
        helper.make_node("ReduceMean", ["pooled"], ["image_embeddings"], axes=[1], keepdims=1),
    ],
    "sam_tiny_encoder",
    [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 1024, 1024])],
    [helper.make_tensor_value_info("image_embeddings", TensorProto.FLOAT, [1, 1, 64, 64])],
)
onnx.save(helper.make_model(enc, opset_imports=[helper.make_opsetid("", 13)]), f"{here}/sam_tiny_encoder.onnx")

inits = [
    numpy_helper.from_array(np.array([1.0, 1.0, 4.0, 4.0], dtype=np.float32), "scales"),
    numpy_helper.from_array(np.array(-1.0, dtype=np.float32), "bias"),
    numpy_helper.from_array(np.array([[0.9]], dtype=np.float32), "iou"),
]
dec = helper.make_graph(
    [
        helper.make_node("Resize", ["image_embeddings", "", "scales"], ["up"], mode="linear"),
        helper.make_node("Neg", ["up"], ["neg"]),
        helper.make_node("Add", ["neg", "bias"], ["masks"]),
        helper.make_node("Identity", ["iou"], ["iou_predictions"]),
    ],
    "sam_tiny_decoder",
    [
        helper.make_tensor_value_info("image_embeddings", TensorProto.FLOAT, [1, 1, 64, 64]),
        helper.make_tensor_value_info("point_coords", TensorProto.FLOAT, [1, "n", 2]),
        helper.make_tensor_value_info("point_labels", TensorProto.FLOAT, [1, "n"]),
        helper.make_tensor_value_info("mask_input", TensorProto.FLOAT, [1, 1, 256, 256]),
        helper.make_tensor_value_info("has_mask_input", TensorProto.FLOAT, [1]),
        helper.make_tensor_value_info("orig_im_size", TensorProto.FLOAT, [2]),
    ],
    [
        helper.make_tensor_value_info("masks", TensorProto.FLOAT, [1, 1, 256, 256]),
        helper.make_tensor_value_info("iou_predictions", TensorProto.FLOAT, [1, 1]),
    ],
    inits,
)
m = helper.make_model(dec, opset_imports=[helper.make_opsetid("", 13)])
onnx.checker.check_model(m)
onnx.save(m, f"{here}/sam_tiny_decoder.onnx")
print("wrote sam_tiny_encoder.onnx and sam_tiny_decoder.onnx")
