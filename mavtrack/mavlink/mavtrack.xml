<?xml version="1.0"?>
<mavlink>
  <!-- mavtrack dialect: the source of truth for mavtrack's own messages.            -->
  <!-- Regenerate mavtrack/mavlink/generated/ after any change:                       -->
  <!--     python -m mavtrack.mavlink.generate      (or: make generate)               -->
  <!-- Message id range used: 52100 - 52199 (inside the 52100-59999 private block).   -->
  <!-- common.xml and what it includes are vendored, unchanged, from pymavlink 2.4.50 -->
  <!-- so that the generated module does not depend on the installed pymavlink's copy. -->
  <include>message_definitions/common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="MAVTRACK_MEASUREMENT_FLAGS" bitmask="true">
      <description>Properties of a MAVTRACK_TARGET_MEASUREMENT.</description>
      <entry value="1" name="MAVTRACK_MEASUREMENT_FLAGS_SIMULATED">
        <description>The measurement was produced by a simulator, not a real sensor.</description>
      </entry>
    </enum>
    <enum name="MAVTRACK_TRACK_STATUS">
      <description>Life-cycle state of a track.</description>
      <entry value="0" name="MAVTRACK_TRACK_STATUS_INITIATING">
        <description>Track is being initiated; the estimate is not yet trustworthy.</description>
      </entry>
      <entry value="1" name="MAVTRACK_TRACK_STATUS_TRACKING">
        <description>Track is being updated by measurements.</description>
      </entry>
      <entry value="2" name="MAVTRACK_TRACK_STATUS_COASTING">
        <description>No recent measurement was accepted; the estimate is a prediction.</description>
      </entry>
      <entry value="3" name="MAVTRACK_TRACK_STATUS_LOST">
        <description>Track has been dropped; this is its last estimate.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="52100" name="MAVTRACK_TARGET_MEASUREMENT">
      <description>One range/bearing/elevation measurement of a target, taken by the ownship's sensor. The angles are in the local level (east-north-up) frame at the ownship.</description>
      <field type="uint64_t" name="time_usec" units="us">Time the measurement was taken, in microseconds on the same clock as the ownship GLOBAL_POSITION_INT.time_boot_ms (the UAV's time since boot); the tracker interpolates the ownship position to it.</field>
      <field type="uint32_t" name="target_id">Sensor-assigned target identifier.</field>
      <field type="float" name="range_m" units="m">Slant range from the ownship to the target.</field>
      <field type="float" name="bearing_rad" units="rad">Bearing of the target, clockwise from true north.</field>
      <field type="float" name="elevation_rad" units="rad">Elevation of the target above the local horizontal plane.</field>
      <field type="float" name="range_sigma_m" units="m">Standard deviation of the range noise.</field>
      <field type="float" name="bearing_sigma_rad" units="rad">Standard deviation of the bearing noise.</field>
      <field type="float" name="elevation_sigma_rad" units="rad">Standard deviation of the elevation noise.</field>
      <field type="uint8_t" name="flags" enum="MAVTRACK_MEASUREMENT_FLAGS" display="bitmask">Measurement properties.</field>
    </message>
    <message id="52101" name="MAVTRACK_TRACK_ESTIMATE">
      <description>The tracker's estimate of one target, sent after each measurement it processes.</description>
      <field type="uint64_t" name="time_usec" units="us">time_usec of the MAVTRACK_TARGET_MEASUREMENT this estimate follows (the estimate's validity time).</field>
      <field type="uint32_t" name="target_id">Target identifier, as in the measurement.</field>
      <field type="int32_t" name="lat" units="degE7">Latitude of the target (WGS-84).</field>
      <field type="int32_t" name="lon" units="degE7">Longitude of the target (WGS-84).</field>
      <field type="float" name="alt_m" units="m">Altitude of the target: height above the WGS-84 ellipsoid (not AMSL; no geoid model is applied), the same datum as lat/lon and as mavtrack's local ENU frame.</field>
      <field type="float" name="vel_east_mps" units="m/s">Target velocity, east component.</field>
      <field type="float" name="vel_north_mps" units="m/s">Target velocity, north component.</field>
      <field type="float" name="vel_up_mps" units="m/s">Target velocity, up component.</field>
      <field type="float" name="speed_mps" units="m/s">Horizontal (ground) speed of the target, sqrt(vel_east^2 + vel_north^2).</field>
      <field type="float" name="course_rad" units="rad">Course over ground, clockwise from true north, in [0, 2*pi).</field>
      <field type="float[21]" name="covariance" invalid="[NaN:]">Row-major upper triangle of the 6x6 covariance of the state [vx, vy, vz, Rx, Ry, Rz]: target velocity (m/s) and target position relative to the ownship (m), both east-north-up. The first six entries are row 0 (P00..P05), the next five row 1 (P11..P15), and so on. Units m^2/s^2, m^2/s and m^2. If unknown, the first element is NaN.</field>
      <field type="uint8_t" name="maneuver">1 if the maneuver detector currently declares a maneuver, else 0.</field>
      <field type="float" name="nis">Normalised innovation squared of the last update (chi-square, 3 degrees of freedom); NaN if there was none.</field>
      <field type="float" name="window_statistic">Maneuver detector's sliding-window sum of NIS; NaN if not yet defined.</field>
      <field type="uint8_t" name="status" enum="MAVTRACK_TRACK_STATUS">Track life-cycle state.</field>
      <field type="uint32_t" name="update_count">Number of measurements accepted into this track so far.</field>
      <field type="float[4]" name="mode_probability" invalid="[NaN]">Probability of each motion model of an interacting-multiple-model filter, in the order of the tracker's [filter.imm] modes (by default cv, right, left); NaN in entries (or all entries) that are unused.</field>
    </message>
    <message id="52102" name="MAVTRACK_SERVICE_COUNTERS">
      <description>The tracker service's accounting, sent periodically: every datagram received is decoded or rejected, every frame is fused, rejected or ignored (received = fused + rejected + ignored, summed over sources). The breakdown by reason and source is in the service's JSON counters line.</description>
      <field type="uint32_t" name="uptime_ms" units="ms">Time since the service started.</field>
      <field type="uint32_t" name="datagrams_received">UDP datagrams received.</field>
      <field type="uint32_t" name="datagrams_dropped">Datagrams dropped unprocessed because the queue was full (the oldest go first).</field>
      <field type="uint32_t" name="decode_rejected">Frames rejected by the decoder: bad CRC, truncated, unknown id, malformed, unsigned, bad signature, replayed.</field>
      <field type="uint32_t" name="frames">Frames decoded.</field>
      <field type="uint32_t" name="fused">Frames used: ownship fixes kept and measurements fused.</field>
      <field type="uint32_t" name="rejected">Frames refused by validation, ownship, gating or ordering.</field>
      <field type="uint32_t" name="ignored">Frames of types the tracker does not use, or from sources it does not accept.</field>
      <field type="uint32_t" name="estimates_sent">Track estimates sent.</field>
      <field type="uint16_t" name="tracks">Tracks held now.</field>
    </message>
  </messages>
</mavlink>
