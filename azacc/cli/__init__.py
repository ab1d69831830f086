"""The `azacc` command line, one module per command. It sits at the edge: it imports the core,
never the reverse."""

import argparse
import sys

from . import correct, design, estimate, flight, monitor, simulate, traffic
from . import map as map_command
from .common import CLIError, command_outputs

__all__ = ["CLIError", "main"]


def parser() -> argparse.ArgumentParser:
    """The `azacc` argument parser, every subcommand's options included."""
    from importlib.metadata import version

    root = argparse.ArgumentParser(
        prog="azacc",
        description="Accuracy of radar bias estimation: where, and how well, radar biases can be "
        "estimated (after D. A. Bedin).",
    )
    root.add_argument("--version", action="version", version=f"azacc {version('azacc')}")
    sub = root.add_subparsers(dest="command", metavar="COMMAND")
    map_command.add_parser(sub)
    sub.add_parser("scenarios", help="list the built-in scenarios")
    design.add_parser(sub)
    simulate.add_parser(sub)
    estimate.add_parser(sub)
    monitor.add_parser(sub)
    correct.add_parser(sub)
    flight.add_parser(sub)
    traffic.add_parser(sub)
    return root


def run_scenarios(args) -> int:
    from .. import scenarios

    for name, radars, description in scenarios.listing():
        print(f"{name}: {len(radars)} radars ({', '.join(radars)}) — {description}")
    return 0


def main(argv: list[str] | None = None) -> int:
    root = parser()
    args = root.parse_args(argv)
    if args.command is None:
        root.print_help()
        return 2
    import os

    try:
        commands = {
            "map": map_command.run_map,
            "scenarios": run_scenarios,
            "optimise": design.run_optimise,
            "sensitivities": design.run_sensitivities,
            "simulate": simulate.run_simulate,
            "estimate": estimate.run_estimate,
            "monitor": monitor.run,
            "correct": correct.run,
            "plan-flight": flight.run,
            "traffic": traffic.run,
        }
        inputs = [
            (f"--{name}" if name not in ("plots", "recording") else name.upper(), value)
            for name in ("scenario", "plots", "routes", "recording")
            + (("corrections",) if args.command == "correct" else ())  # estimate's is an output
            if isinstance(value := getattr(args, name, None), str) and os.path.exists(value)
        ]
        with command_outputs(inputs):
            status = commands[args.command](args)
        sys.stdout.flush()  # here, so that a reader that left early is seen below
        return status
    except BrokenPipeError:
        # The reader of the output left (`azacc ... | head`): stop quietly, as other tools do,
        # with the status of a process ended by SIGPIPE; nothing more is written to the pipe.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + 13
    except (CLIError, ValueError, OSError) as e:
        # CLIError, ScenarioError, PlotFileError and the library's ValueErrors all say what to fix.
        # AZACC_DEBUG=1 shows the traceback instead.
        if os.environ.get("AZACC_DEBUG"):
            raise
        target = getattr(args, "target", None)  # optimise's zone|sites; traffic's --target is a list
        command = " ".join(filter(None, [args.command, target if isinstance(target, str) else None]))
        message = f"{e.filename}: {e.strerror}" if isinstance(e, OSError) and e.filename else str(e)
        print(f"azacc {command}: error: {message}", file=sys.stderr)
        return 2
