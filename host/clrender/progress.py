"""Progress bars on stderr (tqdm), shown only once work takes a moment."""

import sys

DELAY_S = 0.5
MIN_INTERVAL_S = 0.1        # tqdm's default redraw interval


def progress_bar(total, desc, unit, enabled=True):
    """A tqdm bar over `total` units (floats allowed: a pass advances by the
    fraction of the image done); a no-op when disabled."""
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit=unit, disable=not enabled, delay=DELAY_S,
                mininterval=MIN_INTERVAL_S,
                file=sys.stderr, dynamic_ncols=True, leave=False,
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.4g}/{total:.4g} {unit} "
                           "[{elapsed}<{remaining}]")
