"""Studies built on tbsjax's public API (installed as ``tbsjax.studies``; not part of its API).

``paper`` reruns the paper's §5 results and judges its claims (``tbsjax report``).
"""
