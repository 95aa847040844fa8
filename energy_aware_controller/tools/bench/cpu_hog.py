"""A CPU hog for the pacing benchmark (:mod:`.fri_pacing`): spins at normal priority until killed.

    python -m energy_aware_controller.tools.bench.cpu_hog
"""


def main() -> None:
    while True:
        pass


if __name__ == "__main__":
    main()
