<?xml version="1.0"?>
<!--
  hgam: the mission payload of an hgam-fly UAV, on top of MAVLink common.

  What a UAV's payload computer and mesh radio tell its companion computer, so that the flying
  agent can rebuild the observation of hgam_fly/world/observation.py from MAVLink alone:
  its own mission state (data collected, mission energy, charging), the PoIs its sensor sees with
  their remaining data, the shared states of its team mates (relayed, with latency and loss), and
  the lockstep clock.

  Message ids 43100-43199. 42000-42099 (the usual example range) belongs to icarous.xml, which
  ardupilotmega.xml includes; 43100+ is used by no dialect pymavlink ships (a test checks).
  Positions are in the mission frame (x, y in mission units, z altitude in mission units), the
  frame hgam_fly.world uses, not in a vehicle's local NED frame: the provider that fills these
  messages owns the mapping between the two.
  Edit this file, not the generated Python: hgam_fly.link.dialect regenerates it when it changes.
-->
<mavlink>
  <include>common.xml</include>
  <version>1</version>
  <dialect>0</dialect>
  <enums>
    <enum name="HGAM_ROLE">
      <description>Role of a UAV in the team.</description>
      <entry value="0" name="HGAM_ROLE_MUAV">
        <description>Mission UAV: collects data from points of interest.</description>
      </entry>
      <entry value="1" name="HGAM_ROLE_CUAV">
        <description>Charging UAV: recharges mission UAVs in flight.</description>
      </entry>
    </enum>
    <enum name="HGAM_CHARGING_STATE">
      <description>What a UAV's charger is doing this step.</description>
      <entry value="0" name="HGAM_CHARGING_STATE_IDLE">
        <description>No energy transfer.</description>
      </entry>
      <entry value="1" name="HGAM_CHARGING_STATE_GIVING">
        <description>A CUAV transferring energy to charge_partner.</description>
      </entry>
      <entry value="2" name="HGAM_CHARGING_STATE_RECEIVING">
        <description>A MUAV being charged by charge_partner.</description>
      </entry>
    </enum>
    <enum name="HGAM_TEAM_STEP_FLAGS" bitmask="true">
      <description>What an HGAM_TEAM_STEP record also says.</description>
      <entry value="1" name="HGAM_TEAM_STEP_START">
        <description>The leader starts the mission: this is step 0, members lists who flies it.</description>
      </entry>
      <entry value="2" name="HGAM_TEAM_STEP_GOODBYE">
        <description>The sender leaves the mission after this step; the others count it lost from the next one.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="43100" name="HGAM_MISSION_STATUS">
      <description>The sending UAV's own mission state: position in the mission frame, data collected, mission energy, charging. Sent by the vehicle at a fixed rate.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time since the start of the run.</field>
      <field type="uint32_t" name="step">Mission step (the world's step counter).</field>
      <field type="float" name="x">Position in the mission frame, mission units.</field>
      <field type="float" name="y">Position in the mission frame, mission units.</field>
      <field type="float" name="data_collected">Data this UAV has collected since the start, data units.</field>
      <field type="float" name="energy_remaining">Mission battery remaining, battery units; NaN for a CUAV, whose energy is not modelled.</field>
      <field type="float" name="energy_charged">Energy received by charging since the start, battery units; NaN for a CUAV.</field>
      <field type="float" name="energy_consumed">Energy consumed since the start, battery units; NaN for a CUAV.</field>
      <field type="float" name="charge_rate">Energy transferred this step (given by a CUAV, received by a MUAV), battery units per step.</field>
      <field type="uint16_t" name="pois_in_view">Number of PoIs with data left within the view range (sent in HGAM_POIS_IN_VIEW).</field>
      <field type="uint8_t" name="role" enum="HGAM_ROLE">Role of this UAV.</field>
      <field type="uint8_t" name="charging_state" enum="HGAM_CHARGING_STATE">Charging state this step.</field>
      <field type="uint8_t" name="charge_partner">System id of the UAV charging or being charged; 0 when none.</field>
      <field type="uint8_t" name="alive">1 while the UAV is in the mission, 0 after a collision, an empty battery or a loss.</field>
    </message>
    <message id="43101" name="HGAM_POIS_IN_VIEW">
      <description>Up to 12 of the PoIs in view with their remaining data. A view with more PoIs is sent as several messages with increasing offset and the same time_usec.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time of the observation, the same in every part of one view.</field>
      <field type="uint16_t[12]" name="poi_id" invalid="[UINT16_MAX]">World index of each PoI; UINT16_MAX in unused entries.</field>
      <field type="float[12]" name="x">PoI positions in the mission frame, mission units.</field>
      <field type="float[12]" name="y">PoI positions in the mission frame, mission units.</field>
      <field type="float[12]" name="remaining">Data left at each PoI, data units.</field>
      <field type="uint16_t" name="total">PoIs in this view in all parts together.</field>
      <field type="uint16_t" name="offset">Index in the view of this part's first entry.</field>
      <field type="uint8_t" name="count">Entries used in this part (0 to 12).</field>
    </message>
    <message id="43102" name="HGAM_TEAM_STATE">
      <description>A team mate's shared state as the team radio delivered it (after its latency, jitter and loss). One message per mate and delivery.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time at which the mate sampled this state.</field>
      <field type="float" name="x">Mate position in the mission frame, mission units.</field>
      <field type="float" name="y">Mate position in the mission frame, mission units.</field>
      <field type="float" name="z">Mate altitude, mission units.</field>
      <field type="float" name="vx">Mate velocity in the mission frame, mission units per second.</field>
      <field type="float" name="vy">Mate velocity in the mission frame, mission units per second.</field>
      <field type="float" name="battery">Mate battery fraction, 0 to 1 (1 for a CUAV).</field>
      <field type="float" name="energy_remaining">Mate mission energy remaining, battery units; NaN for a CUAV.</field>
      <field type="float" name="energy_charged">Mate energy charged so far, battery units; NaN for a CUAV.</field>
      <field type="uint8_t" name="mate_system">System id of the mate.</field>
      <field type="uint8_t" name="role" enum="HGAM_ROLE">Role of the mate.</field>
      <field type="uint8_t" name="alive">1 while the mate is in the mission.</field>
    </message>
    <message id="43103" name="HGAM_LOCKSTEP">
      <description>The lockstep clock. Vehicle to client: step `step` has begun at time_usec and its telemetry has been sent. Client to vehicle: the client is done with step `step` (its setpoints for the step were sent before this message); the simulator advances one period when every vehicle's client is done.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time at the start of the step.</field>
      <field type="uint32_t" name="step">Step index, from 0.</field>
      <field type="uint32_t" name="period_us" units="us">Length of one step (the control period).</field>
      <field type="uint8_t" name="target_system">Vehicle to client: 0. Client to vehicle: the vehicle's system id.</field>
      <extensions/>
      <field type="uint32_t" name="hold_until_step">Client to vehicle: the setpoints this client sent stand unchanged through this later step, and it sends nothing before then, so the simulator need not wait for it until that step (it waits again at once if the vehicle's arming state or mode changes, which its HEARTBEAT shows). 0: no hold. Vehicle to client: 0.</field>
    </message>
    <message id="43104" name="HGAM_TEAM_STEP">
      <description>One team member's record of one mission step, sent over the team link between companion computers: where it was when the step ended and how far it flew during it. Every member's shadow mission world steps on the same records, so that the worlds agree; each record carries the sender's digest of its world, so that members detect when they do not. Step 0 from the team's leader (flag START) starts the mission for every member.</description>
      <field type="uint64_t" name="time_usec" units="us">Sender's vehicle time at the step.</field>
      <field type="uint64_t" name="members">START: bit i set for every member i that flies the mission. Otherwise 0.</field>
      <field type="uint32_t" name="step">Mission step this record is of, from 0 (the start positions).</field>
      <field type="uint32_t" name="digest_step">Mission step of the sender's world that digest describes.</field>
      <field type="uint32_t" name="digest">CRC-32 of the sender's shadow world after step digest_step: PoI data, energies, charging, who is in the mission.</field>
      <field type="float" name="x">Sender's position at the end of the step, mission frame, mission units.</field>
      <field type="float" name="y">Sender's position at the end of the step, mission frame, mission units.</field>
      <field type="float" name="moved">Distance the sender flew during the step, mission units.</field>
      <field type="uint8_t" name="member">Sender's index in the team (system id minus one).</field>
      <field type="uint8_t" name="alive">1 while the sender flies the mission.</field>
      <field type="uint8_t" name="flags" enum="HGAM_TEAM_STEP_FLAGS" display="bitmask">START, GOODBYE.</field>
    </message>
  </messages>
</mavlink>
