<?xml version="1.0" encoding="UTF-8"?>
<!-- The quality-control station of seed 004, section 4 (Figure 11): wait for digital_in0, locate the part
     with the flange camera, pick it, carry it to the measuring section, measure it over the backlight,
     put it in the next free storage slot or in the reject bin, go back to ready. Devices, poses,
     calibration and storage are in qc_station.toml; `cell run qc_station with sim and parts 20` runs it.
     The steps are SubTrees of qc_subtrees.xml, which the station in the line (qc_line.xml) shares.

     Resumable: when the tree starts (again) with a part already in the gripper (after a Hold or a Stop
     and Reset), it skips getting a part and carries on from measuring it; a part a halted Place had
     already let go gets its record finished first.

     The lifecycle trees ([lifecycle] in qc_station.toml): Stopping and Holding let the arm come to rest
     (and a released part land) and leave the vacuum on only while a part is held; Aborting stops the
     robot now. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <include path="qc_subtrees.xml"/>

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
      <SubTree ID="FinishCutShort" name="a part a halt left at its place" _autoremap="true"/>
      <Fallback name="a part in the gripper">
        <PartHeld name="already holding one"/>
        <Sequence name="get the next part">
          <WaitForDigitalInput name="wait for a part" signal="digital_in0" level="true"/>
          <SubTree ID="GetPart" name="locate and pick" _autoremap="true"/>
        </Sequence>
      </Fallback>
      <SubTree ID="Inspect" name="inspect" _autoremap="true"/>
      <AcceptOrReject name="accept or reject" verdict="{verdict}" part_id="{part_id}" slots_used="{slots_used}"
                      place_pose="{place_pose}" via="{via}" destination="{destination}"/>
      <SubTree ID="PutAway" name="put away" _autoremap="true"/>
      <MoveHome name="back to ready" joints="ready"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Stopping">
    <Sequence name="stopping">
      <SubTree ID="ComeToRest" name="come to rest"/>
      <SubTree ID="ToolSafe" name="tool safe"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Holding">
    <Sequence name="holding">
      <SubTree ID="ComeToRest" name="come to rest"/>
      <SubTree ID="ToolSafe" name="tool safe"/>
    </Sequence>
  </BehaviorTree>
</root>
