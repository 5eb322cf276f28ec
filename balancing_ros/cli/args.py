"""The options the commands share, with one meaning in each.

``--launch [N]``
    Start the nodes (N optimiser nodes, default 1, with the model node and the recorder) for
    this command and stop them at its end; they go on the graph ``--domain``/``--network`` give.
``--output-dir DIR``
    The folder of everything the command writes: the recorder's bags (one folder per run,
    directly in DIR), ``balancing-campaign``'s campaign.csv, summary.md and node logs. A command
    that launches no recorder looks for the bags there.
``--domain N``, ``--network``
    The ROS graph of the command's nodes and of the command itself: domain N (default
    ``ROS_DOMAIN_ID``; a command that launches nodes without either picks a free private
    domain) and discovery over the local network instead of localhost only.
"""

from __future__ import annotations

import argparse
import os
import sys

from balancing_ros.cli.graph import MAX_DOMAIN_ID, Graph, choose_graph


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of nodes: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"at least 1 node, got {value}")
    return value


def add_launch(parser: argparse.ArgumentParser) -> None:
    """``--launch [N]``: ``args.launch`` is None without it, else N (1 when not given)."""
    parser.add_argument(
        "--launch",
        type=_count,
        nargs="?",
        const=1,
        metavar="N",
        help="start the nodes (N optimiser nodes, default 1, the model node and the recorder) "
        "and stop them at the end",
    )


def add_output_dir(
    parser: argparse.ArgumentParser, default: str | None, writes: str, default_text: str = ""
) -> None:
    """``--output-dir DIR`` (a str); ``writes`` names what the command puts there."""
    parser.add_argument(
        "--output-dir",
        default=default,
        metavar="DIR",
        help=f"folder of everything the command writes: {writes} "
        f"(default: {default_text or default})",
    )


def add_graph_arguments(parser: argparse.ArgumentParser) -> None:
    """``--domain N`` and ``--network``."""
    parser.add_argument(
        "--domain",
        type=int,
        help="ROS domain id of the nodes and this command (default: ROS_DOMAIN_ID; when "
        "launching without it: a free private one)",
    )
    parser.add_argument(
        "--network",
        action="store_true",
        help="discover over the local network (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET), "
        "not only on this machine",
    )


def graph_or_error(args: argparse.Namespace, prog: str) -> Graph | None:
    """The graph to launch nodes on, or None after printing why it cannot be had."""
    try:
        return choose_graph(args.domain, args.network)
    except (ValueError, RuntimeError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return None


def join_graph(args: argparse.Namespace) -> None:
    """Put this process on the graph ``--domain``/``--network`` name (for commands that launch
    nothing: no private domain is reserved); ValueError for a domain id out of range."""
    if args.domain is not None:
        if not 0 <= args.domain <= MAX_DOMAIN_ID:
            raise ValueError(f"domain id {args.domain} is outside 0-{MAX_DOMAIN_ID}")
        os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    if args.network:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
