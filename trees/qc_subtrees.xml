<?xml version="1.0" encoding="UTF-8"?>
<!-- The QC station's steps (seed 004, section 4), shared by the station alone (qc_station.xml) and the
     station in the line (qc_line.xml) through <include>. Each SubTree is written to be called with
     _autoremap="true": the keys (part_id, verdict, place_pose, ...) are the caller's.

     A halt (Hold, Stop, Abort) stops the robot where it is and leaves the vacuum as it is. Every Place
     notes a halt on the blackboard (put_down_cut); when the tree starts again with nothing in the
     gripper, the part was let go where it was going (Place had switched the vacuum off: the lifecycle
     trees wait for the arm to be at rest before anything moves, so it fell where it was put), and
     FinishCutShort finishes its record. -->
<root BTCPP_format="4">
  <!-- Locate the part in the picking zone with the flange camera and pick it (steps 1-2). -->
  <BehaviorTree ID="GetPart">
    <Sequence name="get the part">
      <MoveTo name="to the photo pose" pose="photo"/>
      <LocatePart name="locate the part" camera="flange_camera" part="{part_type}" pick_pose="{pick_pose}"
                  part_id="{part_id}"/>
      <Pick name="pick it" pose="{pick_pose}" approach_mm="60"/>
      <RecordPartStep name="record the pick" part_id="{part_id}" step="picked" location="gripper"/>
    </Sequence>
  </BehaviorTree>

  <!-- A carried part that drops stops the robot at once (PartHeld is re-checked every tick). -->
  <BehaviorTree ID="ToBacklight">
    <Fallback name="carry to the measuring section">
      <ReactiveSequence name="carry while held">
        <PartHeld name="still held"/>
        <MoveTo name="over the backlight" joints="measure"/>
      </ReactiveSequence>
      <PartLost name="lost on the way?" part_id="{part_id}" during="the carry to the measuring section"/>
    </Fallback>
  </BehaviorTree>

  <!-- Step 3: over the backlight, the fixed camera measures width, height and the holes. -->
  <BehaviorTree ID="Inspect">
    <Sequence name="inspect">
      <SubTree ID="ToBacklight" name="to the backlight" _autoremap="true"/>
      <MeasurePart name="measure it" camera="fixed_camera" part_id="{part_id}" verdict="{verdict}"
                   reasons="{reasons}" measurement="{measurement}"/>
    </Sequence>
  </BehaviorTree>

  <!-- Step 4: carry the part through {via}, put it down at {place_pose}, finish its record ({destination}). -->
  <BehaviorTree ID="PutAway">
    <Sequence name="put it away">
      <Fallback name="carry to its place">
        <ReactiveSequence name="carry it while held">
          <PartHeld name="held"/>
          <MoveTo name="over its place" joints="{via}"/>
        </ReactiveSequence>
        <PartLost name="lost on its way?" part_id="{part_id}" during="the carry to its place"/>
      </Fallback>
      <Place name="put it down" pose="{place_pose}" approach_mm="50" _onHalted="put_down_cut := true"
             _onSuccess="put_down_cut := false"/>
      <FinishPart name="record its fate" part_id="{part_id}" verdict="{verdict}" reasons="{reasons}"
                  destination="{destination}"/>
    </Sequence>
  </BehaviorTree>

  <!-- A Place halted after "vacuum off" let the part go at its place: finish the record it left open. -->
  <BehaviorTree ID="FinishCutShort">
    <IfThenElse name="a part put down by a halted Place?">
      <Sequence name="a Place was cut short, and nothing is held">
        <ScriptCondition name="cut short?" code="put_down_cut"/>
        <Inverter name="nothing held">
          <PartHeld name="a part in the gripper"/>
        </Inverter>
      </Sequence>
      <FinishPart name="record where it was put" part_id="{part_id}" verdict="{verdict}" reasons="{reasons}"
                  destination="{destination}" _onSuccess="put_down_cut := false"/>
      <AlwaysSuccess name="nothing to finish"/>
    </IfThenElse>
  </BehaviorTree>

  <!-- The lifecycle trees' pieces ([lifecycle] in the station files). -->

  <!-- A halted move brakes for a moment, and the arm refuses a new one until it stands still; a part a
       halted Place let go needs a moment to fall where it was put. -->
  <BehaviorTree ID="ComeToRest">
    <WaitForStandstill name="the arm at rest, a released part down" settle_ms="200"/>
  </BehaviorTree>

  <!-- Tool outputs safe: the vacuum stays on while a part is held (never drop it), and is switched off
       when nothing is (a cup that would grab whatever it touches next). -->
  <BehaviorTree ID="ToolSafe">
    <Fallback name="vacuum on only while a part is held">
      <PartHeld name="holding a part"/>
      <SetVacuum name="vacuum off" on="false"/>
    </Fallback>
  </BehaviorTree>

  <!-- Aborting: stop the robot now, whatever it does; nothing else moves or switches. -->
  <BehaviorTree ID="Aborting">
    <StopRobot name="stop the robot now"/>
  </BehaviorTree>
</root>
