"""``tbsym vehicle-modes``: a vehicle's 15 natural frequencies with the wheelsets held."""

from tbsym.commands.conventions import JSON_HELP

HELP = "print a vehicle's 15 natural frequencies (rad/s) with the wheelsets held"


def add_arguments(parser) -> None:
    parser.add_argument(
        "--vehicle",
        default="locomotive",
        help="built-in vehicle name (locomotive, coach) or a vehicle .toml file (default: locomotive)",
    )
    parser.add_argument("--json", action="store_true",
                        help=JSON_HELP + ': {"vehicle": NAME, "omega": [...] (rad/s)}')


def run(args) -> int:
    import json

    from tbsym.solve.model.vehicle import load_vehicle, natural_frequencies

    vehicle = load_vehicle(args.vehicle)
    omega = natural_frequencies(vehicle)
    if args.json:
        print(json.dumps({"vehicle": vehicle.name, "omega": [float(w) for w in omega]}))
        return 0
    print(f"{vehicle.name}: natural frequencies with the wheelsets held")
    print(f"{'mode':>4}  {'omega (rad/s)':>14}  {'f (Hz)':>8}")
    for i, w in enumerate(omega, 1):
        print(f"{i:>4}  {w:>14.4f}  {w / (2 * 3.141592653589793):>8.4f}")
    return 0
