"""Package data: a copy of the catalogue's reference vehicle (``problems/reference-vehicle.toml``,
each number with its source), so that :func:`hevopt.reference_vehicle` works in an installed
package, which has no ``problems/`` folder. tests/test_api.py checks the two files are identical.
"""
