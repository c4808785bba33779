"""The live view of a run: the annotated camera and live traces in a browser (``host run --view``).

:class:`ViewPublisher` is the loop's side (two observers that only keep references);
:class:`ViewServer` draws, encodes and serves on its own threads; the renderers draw the
camera frame with the tracker's and controller's state on it, or a top-down map without a
camera. See docs/view.md.
"""

from host.view.publisher import PublisherConfig, TraceSample, ViewPublisher, row_status
from host.view.render import (CameraAnnotator, CameraAnnotatorConfig, Renderer, TopDownConfig, TopDownRenderer,
                              encode_jpeg, reference_path)
from host.view.server import ViewConfig, ViewServer, host_allowed, is_loopback, parse_bind, parse_since

__all__ = ["CameraAnnotator", "CameraAnnotatorConfig", "PublisherConfig", "Renderer", "TopDownConfig",
           "TopDownRenderer", "TraceSample", "ViewConfig", "ViewPublisher", "ViewServer", "encode_jpeg", "host_allowed",
           "is_loopback", "parse_bind", "parse_since", "reference_path", "row_status"]
