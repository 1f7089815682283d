<?xml version="1.0" encoding="UTF-8"?>
<!-- The QC station of seed 004 in its line (section 6; qc_line.toml, trees/line.toml): the same steps as
     the station alone (qc_subtrees.xml), with its neighbours. Parts come from the SCARA's unloading
     section, a collision zone both robots reach into: locating and picking happen inside InZone, and
     the visit ends over the backlight, out of the zone. Rejected parts go to the reject bin; accepted
     ones to the mobile robot when it waits at the dock (digital_in2), else to the local storage
     (amr_policy = "hold") or the station waits for the AMR with the part (amr_policy = "wait", or the
     storage is full). While the AMR waits and the storage has parts, they go to it first. A part put on
     the AMR's deck is said on digital_out1 until the AMR leaves.

     Resumable as the station alone: a part held after a halt is carried on (measured, or handed to the
     AMR when it came from storage: from_storage), a part a halted Place let go gets its record finished.

     Runs in the line: cell run line with sim. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <include path="qc_subtrees.xml"/>

  <BehaviorTree ID="Main">
    <Sequence name="shift">
      <SetDigitalOutput name="no part placed (yet)" signal="digital_out1" value="false"/>
      <MoveHome name="go to ready" joints="ready"/>
      <KeepRunningUntilFailure name="job after job">
        <SubTree ID="NextJob" name="job" _autoremap="true"/>
      </KeepRunningUntilFailure>
    </Sequence>
  </BehaviorTree>

  <!-- One job per call, chosen by its conditions; a job that fails fails the shift: a zone fault or a
       lost part must stop the station, not be skipped. -->
  <BehaviorTree ID="NextJob">
    <Sequence name="next job">
      <SubTree ID="FinishCutShort" name="a part a halt left at its place" _autoremap="true"/>
      <IfThenElse name="a part from storage in hand?">
        <Sequence name="holding a part taken from storage">
          <ScriptCondition name="taken from storage?" code="from_storage"/>
          <PartHeld name="still held"/>
        </Sequence>
        <SubTree ID="StoredToAMR" name="on to the AMR" _autoremap="true"/>
        <IfThenElse name="the AMR waits for stored parts?">
          <Sequence name="AMR ready, parts in storage, hands free">
            <DigitalInputIs name="AMR ready?" signal="digital_in2"/>
            <ScriptCondition name="parts in storage?" code="slots_used > 0"/>
            <Inverter name="hands free">
              <PartHeld name="holding one"/>
            </Inverter>
          </Sequence>
          <SubTree ID="StorageToAMR" name="storage to the AMR" _autoremap="true"/>
          <IfThenElse name="a part to inspect?">
            <Fallback name="a part in hand, or one in the unloading section">
              <PartHeld name="already holding one"/>
              <DigitalInputIs name="part in the unloading section?" signal="digital_in0"/>
            </Fallback>
            <SubTree ID="Cycle" name="inspect" _autoremap="true"/>
            <Sleep name="nothing to do" msec="100"/>
          </IfThenElse>
        </IfThenElse>
      </IfThenElse>
    </Sequence>
  </BehaviorTree>

  <!-- The QC cycle with the part from the SCARA: get it inside the zone, measure, route, put away. -->
  <BehaviorTree ID="Cycle">
    <Sequence name="cycle">
      <Fallback name="a part in the gripper">
        <PartHeld name="already holding one"/>
        <Sequence name="take it from the SCARA">
          <Script name="a part of our own" code="from_storage := false"/>
          <InZone name="in the SCARA's zone" zone="pick">
            <Sequence name="visit">
              <SubTree ID="GetPart" name="locate and pick" _autoremap="true"/>
              <SubTree ID="ToBacklight" name="out of the zone" _autoremap="true"/>
            </Sequence>
          </InZone>
        </Sequence>
      </Fallback>
      <SubTree ID="Inspect" name="inspect" _autoremap="true"/>
      <IfThenElse name="where it goes">
        <Sequence name="accepted, for the AMR?">
          <ScriptCondition name="accepted?" code="verdict == 'accept'"/>
          <Fallback name="the AMR is there, or we wait for it">
            <DigitalInputIs name="AMR ready" signal="digital_in2"/>
            <ScriptCondition name="waiting for the AMR?" code="amr_policy == 'wait'"/>
            <DigitalInputIs name="storage full" signal="digital_in1"/>
          </Fallback>
        </Sequence>
        <Sequence name="to the AMR">
          <WaitForDigitalInput name="wait for the AMR" signal="digital_in2" timeout_ms="{amr_wait_ms}"/>
          <Script name="its destination" code="destination := 'amr'"/>
          <SubTree ID="HandOff" name="hand off" _autoremap="true"/>
        </Sequence>
        <Sequence name="to storage or the bin">
          <AcceptOrReject name="accept or reject" verdict="{verdict}" part_id="{part_id}" slots_used="{slots_used}"
                          place_pose="{place_pose}" via="{via}" destination="{destination}"/>
          <SubTree ID="PutAway" name="put away" _autoremap="true"/>
        </Sequence>
      </IfThenElse>
      <MoveHome name="back to ready" joints="ready"/>
    </Sequence>
  </BehaviorTree>

  <!-- The last part put in storage, out again for the AMR (seed 004, section 6: "from the local
       warehouse area to the LD-90 mobile robot"). -->
  <BehaviorTree ID="StorageToAMR">
    <Sequence name="storage to the AMR">
      <StoredPart name="the last part stored" slots_used="{slots_used}" pick_pose="{pick_pose}" via="{via}"
                  slot="{stored_slot}"/>
      <MoveTo name="over the storage" joints="{via}"/>
      <Pick name="take it from storage" pose="{pick_pose}" approach_mm="50"/>
      <!-- Its record was finished when it was stored; the slot is free again. -->
      <Script name="out of storage" code="slots_used -= 1; from_storage := true; part_id := ''"/>
      <SubTree ID="StoredToAMR" name="on to the AMR" _autoremap="true"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="StoredToAMR">
    <Sequence name="a stored part to the AMR">
      <WaitForDigitalInput name="wait for the AMR" signal="digital_in2" timeout_ms="{amr_wait_ms}"/>
      <SubTree ID="HandOff" name="hand off" _autoremap="true"/>
      <Script name="handed over" code="from_storage := false"/>
      <MoveHome name="back to ready" joints="ready"/>
    </Sequence>
  </BehaviorTree>

  <!-- Onto the AMR's deck, the record finished (an inspected part), then "placed" until the AMR goes. -->
  <BehaviorTree ID="HandOff">
    <Sequence name="to the AMR">
      <Fallback name="carry to the AMR">
        <ReactiveSequence name="carry it while held">
          <PartHeld name="held"/>
          <MoveTo name="over the AMR" joints="over_amr"/>
        </ReactiveSequence>
        <PartLost name="lost on its way?" part_id="{part_id}" during="the carry to the AMR"/>
      </Fallback>
      <Place name="onto the AMR's deck" pose="amr_deck" approach_mm="50" _onHalted="put_down_cut := true"
             _onSuccess="put_down_cut := false"/>
      <FinishPart name="record its fate" part_id="{part_id}" verdict="{verdict}" reasons="{reasons}"
                  destination="amr" _skipIf="from_storage"/>
      <!-- In a line of cells (cell line) the AMR is the next cell's: the part goes over to it. -->
      <HandOver name="hand it over" part_id="{part_id}" from_storage="{from_storage}" slot="{stored_slot}"/>
      <SetDigitalOutput name="part placed" signal="digital_out1" value="true"/>
      <WaitForDigitalInput name="the AMR took it" signal="digital_in2" level="false" timeout_ms="10000"/>
      <SetDigitalOutput name="placed: back to 0" signal="digital_out1" value="false"/>
    </Sequence>
  </BehaviorTree>

  <!-- Lifecycle: come to rest, bring the robot out of the SCARA's zone if it stopped in it (the zone is
       given back once it is out and at rest: the SCARA waits until then), tool and outputs safe. -->
  <BehaviorTree ID="OutOfTheZone">
    <Fallback name="out of the SCARA's zone">
      <Inverter name="not in the zone">
        <RobotInZone name="in the zone?" zone="pick"/>
      </Inverter>
      <MoveTo name="out to the backlight" joints="measure"/>
    </Fallback>
  </BehaviorTree>

  <BehaviorTree ID="Stopping">
    <Sequence name="stopping">
      <SubTree ID="ComeToRest" name="come to rest"/>
      <SubTree ID="OutOfTheZone" name="leave the zone"/>
      <ReleaseZone name="give the zone back" zone="pick" wait="false"/>
      <SubTree ID="ToolSafe" name="tool safe"/>
      <SetDigitalOutput name="no part placed" signal="digital_out1" value="false"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Holding">
    <Sequence name="holding">
      <SubTree ID="ComeToRest" name="come to rest"/>
      <SubTree ID="OutOfTheZone" name="leave the zone"/>
      <SubTree ID="ToolSafe" name="tool safe"/>
    </Sequence>
  </BehaviorTree>
</root>
