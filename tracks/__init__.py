"""Race tracks for hexsitl: gates, bounds and start pose in the NED world frame, stored as TOML.

Bundled tracks (the paper's four, lifted to 1.5 m above home) load by name; see list_tracks().
"""

from hexsitl.tracks.plot import plot_track, save_track_png
from hexsitl.tracks.track import SCHEMA_VERSION, Gate, Track, list_tracks, load_track

__all__ = ["SCHEMA_VERSION", "Gate", "Track", "list_tracks", "load_track", "plot_track", "save_track_png"]
