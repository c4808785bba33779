"""The vision feed: frames to measurements, and the frame statistics the summary reports."""

import numpy as np

from host.interfaces import Pose2D, PoseMeasurement


def test_the_vision_feed_keeps_fixed_memory_over_a_long_run():
    """The feed's statistics (frames, gaps, the processing-time percentiles) cost the same
    memory after 30 frames as after 3000: no per-frame list (an hour at 30 fps is 10^5 frames)."""
    from host.interfaces import Frame
    from host.vision_feed import VisionFeed

    class Camera:
        def __init__(self):
            self.k, self.fresh = 0, True

        def read(self, timeout_s=1.0):  # one new frame per poll
            self.fresh = not self.fresh
            if self.fresh:
                return None
            self.k += 1 + (self.k % 7 == 0)  # a gap now and then
            return Frame(np.zeros((4, 4, 3), np.uint8), self.k / 30, self.k, self.k / 30)

        def close(self):
            pass

    def fed(n):
        feed = VisionFeed(Camera(), lambda f: [PoseMeasurement(f.capture_time_s, Pose2D(0.0, 0.0, 0.0), 1.0)])
        for _ in range(n):
            feed.poll()
        st = feed.stats
        return st, {k: len(v) for k, v in vars(st).items() if isinstance(v, (dict, list, tuple, set))}

    (short, short_sizes), (long, long_sizes) = fed(30), fed(3000)
    assert long.frames == 3000 and long.dropped > 400  # the gaps were counted
    assert long_sizes == short_sizes and len(long.processing_ms.counts) == len(short.processing_ms.counts)
    assert 0 < long.processing_ms.percentile(50) <= long.processing_ms.percentile(99) < 50.0  # ms
