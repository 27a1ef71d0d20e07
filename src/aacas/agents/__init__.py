"""The built-in components: each module holds one kind (parameters, numpy and compiled rules).

- :mod:`aacas.agents.aacas`: the AACAS evader (``"aacas"``);
- :mod:`aacas.agents.lead_point`: the paper's lead-point pursuer (``"lead_point"``).
"""

from aacas.agents import aacas, lead_point  # noqa: F401  (register the kinds)
