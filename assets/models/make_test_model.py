#!/usr/bin/env python3
"""Writes the tiny ONNX test models used by tests/onnx_depth.rs.

Run from anywhere (needs the `onnx` package):  python assets/models/make_test_model.py

* shorthand_depth.onnx: input `image` float32 [1,3,256,320] (RGB in [0,1]),
  output `depth` [1,1,256,320] = max(image[:,0:1], 1/255) ** (-gamma/2),
  gamma = 2.2: the paper's shorthand I = (1/d^2)^(1/gamma) inverted, i.e.
  `stenoscope::pipeline::depth::shorthand_depth(red01, 2.2)` per pixel.
* bad_shape.onnx: same input, output `depth` [1,2,256,320] (wrong channel count).
* nan_depth.onnx: same input, output `depth` [1,1,256,320] = sqrt(-1 - red): all NaN.
"""

import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

H, W = 256, 320
GAMMA = 2.2
HERE = os.path.dirname(os.path.abspath(__file__))


def const(name, values, dtype=np.float32):
    return numpy_helper.from_array(np.array(values, dtype=dtype), name=name)


def slice_channels(out, start, end):
    """Slice of `image` along axis 1, channels [start, end)."""
    inits = [
        const(f"{out}_starts", [start], np.int64),
        const(f"{out}_ends", [end], np.int64),
        const(f"{out}_axes", [1], np.int64),
    ]
    node = helper.make_node("Slice", ["image", f"{out}_starts", f"{out}_ends", f"{out}_axes"], [out])
    return node, inits


def save(name, nodes, inits, out_channels):
    graph = helper.make_graph(
        nodes,
        name.removesuffix(".onnx"),
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 3, H, W])],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, out_channels, H, W])],
        initializer=inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)], producer_name="stenoscope")
    model.ir_version = 8
    onnx.checker.check_model(model, full_check=True)
    onnx.save(model, os.path.join(HERE, name))


def shorthand():
    s, inits = slice_channels("red", 0, 1)
    inits += [const("floor", 1.0 / 255.0), const("exponent", -GAMMA / 2.0)]
    nodes = [
        s,
        helper.make_node("Max", ["red", "floor"], ["clamped"]),
        helper.make_node("Pow", ["clamped", "exponent"], ["depth"]),
    ]
    save("shorthand_depth.onnx", nodes, inits, 1)


def bad_shape():
    s, inits = slice_channels("red_green", 0, 2)
    inits += [const("one", 1.0)]
    nodes = [s, helper.make_node("Add", ["red_green", "one"], ["depth"])]
    save("bad_shape.onnx", nodes, inits, 2)


def nan_depth():
    s, inits = slice_channels("red", 0, 1)
    inits += [const("minus_one", -1.0)]
    nodes = [
        s,
        helper.make_node("Sub", ["minus_one", "red"], ["negative"]),
        helper.make_node("Sqrt", ["negative"], ["depth"]),
    ]
    save("nan_depth.onnx", nodes, inits, 1)


if __name__ == "__main__":
    shorthand()
    bad_shape()
    nan_depth()
