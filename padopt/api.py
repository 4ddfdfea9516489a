"""The functions engineers script against: evaluate a layout under a design, at either fidelity.

A facade over the layers below (the implementations live in padopt.design.evaluate): nothing inside padopt
imports it; scripts, studies and tests may.
"""
from padopt.design.evaluate import FIDELITIES, evaluate, evaluator

__all__ = ["FIDELITIES", "evaluate", "evaluator"]
