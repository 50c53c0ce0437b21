"""Helpers of the decision-quality benchmark (``benchmarks/quality.py``): the benchmark domains'
RDDL text and instance writers, episode statistics and the pomdp_py bridge.

Benchmark code only: the ``rospomdp`` package never imports it.
"""
