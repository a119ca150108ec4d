"""Defaults of the Monte Carlo control chart, in a module light enough for the CLI parser.

``recgen design --help`` shows them without importing numpy or the design
package (tests/commands/test_cli.py keeps the parser free of heavy imports);
:mod:`recgen.design.control_chart` uses the same values.
"""

#: Draws in a design run (the thesis used 30; ``recgen design --draws N`` for more).
DEFAULT_DRAWS = 500
DEFAULT_SEED = 2001
#: Relative variance of each perturbed parameter (thesis sec. 17.6: 0.01, sigma 10 %).
DEFAULT_VARIANCE = 0.01
#: Largest share of a compensated loop's draws that may be unstable (``[chart] max_unstable``).
DEFAULT_MAX_UNSTABLE = 0.01
#: The drive file's ``[chart] draws`` range (and ``--draws``).
MIN_DRAWS = 3
MAX_DRAWS = 10_000_000
#: Largest relative variance accepted (sigma 50 %; the thesis' 0.01 is sigma 10 %).
MAX_VARIANCE = 0.25
