<?xml version="1.0" encoding="UTF-8"?>
<!-- The quality-control station of seed 004, section 4 (Figure 11): wait for digital_in0, locate the part
     with the flange camera, pick it, carry it to the measuring section, measure it over the backlight,
     put it in the next free storage slot or in the reject bin, go back to ready. Devices, poses,
     calibration and storage are in qc_station.toml; `cell run qc_station with sim and parts 20` runs it.

     Resumable: when the tree starts (again) with a part already in the gripper (after a Hold or a Stop
     and Reset), it skips getting a part and carries on from measuring it. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="shift">
      <MoveHome name="go to ready" joints="ready"/>
      <KeepRunningUntilFailure name="cycle after cycle">
        <SubTree ID="Cycle" name="cycle" _autoremap="true"/>
      </KeepRunningUntilFailure>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Cycle">
    <Sequence name="cycle">
      <Fallback name="a part in the gripper">
        <PartHeld name="already holding one"/>
        <Sequence name="get the next part">
          <WaitForDigitalInput name="wait for a part" signal="digital_in0" level="true"/>
          <MoveTo name="to the photo pose" pose="photo"/>
          <LocatePart name="locate the part" camera="flange_camera" part="{part_type}" pick_pose="{pick_pose}"
                      part_id="{part_id}"/>
          <Pick name="pick it" pose="{pick_pose}" approach_mm="60"/>
          <RecordPartStep name="record the pick" part_id="{part_id}" step="picked" location="gripper"/>
        </Sequence>
      </Fallback>

      <!-- A carried part that drops stops the robot at once (PartHeld is re-checked every tick). -->
      <Fallback name="carry to the measuring section">
        <ReactiveSequence name="carry while held">
          <PartHeld name="still held"/>
          <MoveTo name="over the backlight" joints="measure"/>
        </ReactiveSequence>
        <PartLost name="lost on the way?" part_id="{part_id}" during="the carry to the measuring section"/>
      </Fallback>

      <MeasurePart name="measure it" camera="fixed_camera" part_id="{part_id}" verdict="{verdict}"
                   reasons="{reasons}" measurement="{measurement}"/>
      <AcceptOrReject name="accept or reject" verdict="{verdict}" part_id="{part_id}" slots_used="{slots_used}"
                      place_pose="{place_pose}" via="{via}" destination="{destination}"/>

      <Fallback name="carry to its place">
        <ReactiveSequence name="carry it while held">
          <PartHeld name="held"/>
          <MoveTo name="over its place" joints="{via}"/>
        </ReactiveSequence>
        <PartLost name="lost on its way?" part_id="{part_id}" during="the carry to its place"/>
      </Fallback>
      <Place name="put it down" pose="{place_pose}" approach_mm="50"/>
      <FinishPart name="record its fate" part_id="{part_id}" verdict="{verdict}" reasons="{reasons}"
                  destination="{destination}"/>
      <MoveHome name="back to ready" joints="ready"/>
    </Sequence>
  </BehaviorTree>
</root>
