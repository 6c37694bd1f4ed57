<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant defaults of the mrdrive graph (FASTDDS_DEFAULT_PROFILES_FILE,
  set by scripts/env.sh and by `mrdrive run`; for `ros2 run` export it yourself).
  Only discovery timing changes; where DDS talks (ROS_AUTOMATIC_DISCOVERY_RANGE=
  LOCALHOST) is still set by ROS.
  Why: a plant refuses to start when another plant or /clock is on its domain, and it
  waits its `discovery_s` window to see them.  With Fast DDS's defaults (participant
  announcements every 3 s) a new participant took up to 2.9 s to see one already
  running (bench/bench_discovery.py), longer than that window; announcing every
  0.25 s (and ten initial announcements 50 ms apart) bounds it to about 1.1 s.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="mrdrive_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>20</sec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
            <initialAnnouncements>
              <count>10</count>
              <period><sec>0</sec><nanosec>50000000</nanosec></period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
