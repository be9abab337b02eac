"""Command-line options shared by render, view and report."""

import argparse


def add_common(parser):
    """Options every subcommand takes."""
    parser.add_argument("--device", help="OpenCL device: 'P:D' indices or a substring of its name or its "
                                         "platform's version, e.g. debian (default: pip's PoCL CPU where its "
                                         "compiler builds here, else the next PoCL CPU that does; "
                                         "env CLRENDER_DEVICE)")
    parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show tracebacks")


def add_scene_options(parser):
    """The scene argument and --set, shared by render, view and report."""
    parser.add_argument("scene", nargs="?", default=None,
                        help="TinyRender TOML scene, or the name of a shipped scene "
                             "(`clrender scenes`; default: showcase)")
    parser.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                        help="override a scene key (value parsed as TOML), repeatable")


def add_cluster_option(parser):
    parser.add_argument("--cluster", metavar="SPEC",
                        help="render the passes on a Dask cluster: tcp://HOST:8786, or local[:N] for N "
                             "worker processes here (env CLRENDER_CLUSTER; needs pip install \".[cluster]\")")
