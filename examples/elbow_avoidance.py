"""Runs elbow_sphere with and without obstacle avoidance and compares them.

python examples/elbow_avoidance.py            # the full 4 s run
python examples/elbow_avoidance.py --short    # 2.5 s (the elbow has reached the sphere)
"""

import argparse

from oac_drake.cli import summary_table
from oac_drake.scenarios.scenario import load_scenario
from oac_drake.simulation import run_scenario


def main(argv: list[str] | None = None) -> list[dict]:
    """Runs elbow_sphere under "none" and "adaptive", prints the table and the comparison.

    Args:
        argv: the command-line arguments; None reads ``sys.argv``.

    Returns:
        The metrics of the two runs, "none" first.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", action="store_true", help="simulate 2.5 s only")
    args = parser.parse_args(argv)
    scenario = load_scenario("elbow_sphere")
    duration = 2.5 if args.short else None
    rows = [run_scenario(scenario, c, duration=duration).metrics for c in ("none", "adaptive")]
    print(summary_table(rows))
    without, with_ = rows
    print(
        f"\nWithout avoidance the arm goes {without['max_soi_penetration_m'] * 1e3:.1f} mm into "
        f"the sphere of influence; with it, {with_['max_soi_penetration_m'] * 1e3:.1f} mm, "
        f"for an end-effector RMS error of {with_['ee_rms_error_m'] * 1e3:.2f} mm."
    )
    return rows


if __name__ == "__main__":
    main()
