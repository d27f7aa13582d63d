#!/usr/bin/python3
"""Writes a tiny, hand-weighted ONNX "bee segmentation" model for tests.

Run with Debian's interpreter, which has python3-onnx and python3-numpy:

    /usr/bin/python3 scripts/make_tiny_bee_model.py OUT.onnx [options]

The model is a darkness detector, small enough that a test can compute its
output exactly:

    input  "image": float 1 x 1 x H x W (H, W dynamic), x = v * scale - mean
    Conv   K x K, every weight -gain / K^2, bias +bias, zero padding K // 2,
           out_channels identical output channels
    Sigmoid (left out with --logit)
    output "bee":   float 1 x out_channels x H x W

so each output pixel is sigmoid(bias - gain * box_mean_KxK(x)), where pixels
outside the image count as x = 0. With the defaults (K = 3, gain 10, bias 5)
and scale 1/255 a black region gives sigmoid(5) = 0.9933, mid-grey 0.5 and
white sigmoid(-5) = 0.0067: dark pixels look like bees.

--out-channels 2 makes a model whose output has the wrong shape for a
heatmap, so tests can check it is refused.
"""

import argparse
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

# OpenCV 4.6's ONNX importer is tested against these opsets; Conv and
# Sigmoid are unchanged in later ones.
OPSET = 11
IR_VERSION = 7


def build_model(kernel: int, gain: float, bias: float, logit: bool, out_channels: int) -> onnx.ModelProto:
    weight = np.full((out_channels, 1, kernel, kernel), -gain / (kernel * kernel), dtype=np.float32)
    bias_vector = np.full((out_channels,), bias, dtype=np.float32)
    pad = kernel // 2

    conv_output = "logit" if not logit else "bee"
    nodes = [
        helper.make_node(
            "Conv",
            inputs=["image", "darkness_weight", "darkness_bias"],
            outputs=[conv_output],
            kernel_shape=[kernel, kernel],
            pads=[pad, pad, pad, pad],
            strides=[1, 1],
            dilations=[1, 1],
            group=1,
            name="darkness_conv",
        )
    ]
    if not logit:
        nodes.append(helper.make_node("Sigmoid", inputs=["logit"], outputs=["bee"], name="bee_probability"))

    graph = helper.make_graph(
        nodes,
        "tiny_bee_darkness",
        inputs=[helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, 1, "H", "W"])],
        outputs=[helper.make_tensor_value_info("bee", TensorProto.FLOAT, [1, out_channels, "H", "W"])],
        initializer=[
            numpy_helper.from_array(weight, name="darkness_weight"),
            numpy_helper.from_array(bias_vector, name="darkness_bias"),
        ],
    )
    model = helper.make_model(
        graph,
        producer_name="combwatch/scripts/make_tiny_bee_model.py",
        opset_imports=[helper.make_opsetid("", OPSET)],
    )
    model.ir_version = IR_VERSION
    onnx.checker.check_model(model)
    return model


def main(argv) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", help="path of the .onnx file to write")
    parser.add_argument("--kernel", type=int, default=3, help="odd conv kernel size (default 3)")
    parser.add_argument("--gain", type=float, default=10.0, help="darkness gain k (default 10)")
    parser.add_argument("--bias", type=float, default=5.0, help="logit bias b (default 5)")
    parser.add_argument("--logit", action="store_true", help="leave out the Sigmoid: output logits")
    parser.add_argument("--out-channels", type=int, default=1, help="output channels (default 1)")
    args = parser.parse_args(argv)
    if args.kernel < 1 or args.kernel % 2 == 0:
        parser.error("--kernel must be odd and >= 1")
    if args.out_channels < 1:
        parser.error("--out-channels must be >= 1")

    model = build_model(args.kernel, args.gain, args.bias, args.logit, args.out_channels)
    onnx.save(model, args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
