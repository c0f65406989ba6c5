"""Repairs of the exported ONNX graph, where the exporter's output and JAX's meaning differ.

A JAX reshape names every output dimension, a zero-sized one included (an empty group: a
model without hinge angles, without external forces). ONNX `Reshape` reads a 0 in its target
shape as "copy this dimension from the input" unless `allowzero=1`, so the exporter's
reshape of an empty array to `(1, 0)` is refused by ONNX Runtime. Every `Reshape` whose target
is a constant holding a 0 (and no -1, which `allowzero` forbids beside it) is given
`allowzero=1`: JAX's meaning.
"""

from __future__ import annotations

import numpy as np
import onnx
from onnx import helper, numpy_helper


def _constants(graph: onnx.GraphProto, outer: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    consts = dict(outer)
    consts.update({i.name: numpy_helper.to_array(i) for i in graph.initializer})
    for node in graph.node:
        if node.op_type == "Constant":
            for a in node.attribute:
                if a.name == "value":
                    consts[node.output[0]] = numpy_helper.to_array(a.t)
    return consts


def _subgraphs(node: onnx.NodeProto) -> list[onnx.GraphProto]:
    graphs = []
    for a in node.attribute:
        if a.type == onnx.AttributeProto.GRAPH:
            graphs.append(a.g)
        elif a.type == onnx.AttributeProto.GRAPHS:
            graphs.extend(a.graphs)
    return graphs


def allow_zero_sized_reshapes(graph: onnx.GraphProto, outer: dict[str, np.ndarray] | None = None) -> int:
    """Give `allowzero=1` to the reshapes of `graph` (and its subgraphs) to a constant shape
    with a zero-sized dimension; returns how many were changed."""
    consts = _constants(graph, outer or {})
    producers = {out: node for node in graph.node for out in node.output}

    def value(name: str) -> np.ndarray | None:
        if name in consts:
            return consts[name]
        node = producers.get(name)
        if node is not None and node.op_type == "Concat":
            parts = [value(i) for i in node.input]
            if all(p is not None for p in parts):
                return np.concatenate([np.ravel(p) for p in parts if p is not None])
        return None

    changed = 0
    for node in graph.node:
        for sub in _subgraphs(node):
            changed += allow_zero_sized_reshapes(sub, consts)
        if node.op_type != "Reshape" or len(node.input) < 2:
            continue
        shape = value(node.input[1])
        if shape is None or not np.any(shape == 0) or np.any(shape == -1):
            continue
        kept = [a for a in node.attribute if a.name != "allowzero"]
        del node.attribute[:]
        node.attribute.extend([*kept, helper.make_attribute("allowzero", 1)])
        changed += 1
    return changed
