"""Device sample clock -> ROS time, and device sample index -> published index (ROS-free).

A device counts samples on its own crystal; the host sees each chunk some latency after
its last sample. :class:`Timeline` maps both:

* **stamp** of the first sample = device time + offset. The offset is estimated as the
  *smallest* (host receive time - device time of the chunk's last sample) seen, i.e.
  the offset plus the minimum transport latency. It follows the observations with a
  limited slew (at most ``max_step`` [s] per chunk downwards, ``drift`` [s/s] upwards,
  which covers crystal drift of 200 ppm), so consecutive stamps agree with the sample
  clock to within ``max_step``. Stamps never go backwards.
* **first_sample_index** published = device index + a base (0 until the first
  re-anchor, so it is the device's own counter). When the device restarts
  its counters (index goes backwards) or is re-opened, the mapping is re-anchored: the
  offset is re-estimated and the index continues after the last published one, jumping
  forward by the time that passed, so consumers see a gap of the right length, never an
  index or a stamp going backwards.
* A device paused on purpose without losing samples (a replay held while its node is
  inactive) calls :meth:`Timeline.resume`: the next chunk moves the offset forward to
  the observed one (stamps jump to the present) while the index stays contiguous.
"""

from dataclasses import dataclass


@dataclass
class Mapped:
    stamp: float          # [s] ROS time of the first sample
    index: int            # published first_sample_index
    gap: int              # samples missing before this chunk (0 if contiguous)
    reanchored: bool


class Timeline:
    def __init__(self, max_step=1e-3, drift=200e-6):
        self.max_step, self.drift = float(max_step), float(drift)
        self.offset = None        # [s] ROS time - device time (incl. minimum latency)
        self.anchors = 0
        self._dev_next = None     # expected next device index
        self._pub_next = 0        # next published index
        self._base = 0            # published index - device index
        self._last_stamp = None   # [s] stamp of the previous chunk's first sample
        self._last_end = None     # [s] time just after the previous chunk's last sample
        self._last_host = None
        self._rate = None
        self._force = False
        self._resume = False

    def resume(self):
        """The device paused without losing samples: catch the stamps up on the next chunk,
        keep the index contiguous (no gap)."""
        self._resume = True

    def reanchor(self):
        """The device was re-opened (or restarted): re-estimate on the next chunk."""
        self._force = True

    def map(self, device_index, n, rate, host_ros_time) -> Mapped:
        """device_index/n/rate of a chunk received at host_ros_time [s] -> stamp and index."""
        device_index, n, rate = int(device_index), int(n), float(rate)
        observed = host_ros_time - (device_index + n) / rate
        reanchor = (self.offset is None or self._force or rate != self._rate
                    or device_index < self._dev_next)
        gap = 0
        if reanchor:
            if self.offset is not None:
                self.anchors += 1
            self._force = False
            self.offset = observed
            stamp = device_index / rate + self.offset
            if self._last_end is not None:
                # continue after what was published; the index jumps by the time that passed
                stamp = max(stamp, self._last_end)
                gap = max(0, int(round((stamp - self._last_end) * rate)))
                self.offset = stamp - device_index / rate
            # first anchor: publish the device's own counter; later ones continue after it
            self._base = 0 if self._last_end is None else self._pub_next + gap - device_index
            self._rate = rate
        else:
            gap = device_index - self._dev_next
            if self._resume:
                self.offset = max(self.offset, observed)
            elif observed < self.offset:
                self.offset = max(observed, self.offset - self.max_step)
            else:
                dt = max(0.0, host_ros_time - self._last_host)
                self.offset = min(observed, self.offset + self.drift * dt)
            stamp = device_index / rate + self.offset
        self._resume = False
        if self._last_stamp is not None and stamp <= self._last_stamp:
            stamp = self._last_stamp + 1e-9          # never backwards
        index = device_index + self._base
        self._dev_next = device_index + n
        self._pub_next = index + n
        self._last_stamp = stamp
        self._last_end = stamp + n / rate
        self._last_host = host_ros_time
        return Mapped(stamp, index, gap, reanchor)
