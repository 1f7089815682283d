<?xml version="1.0" encoding="UTF-8"?>
<!-- Station scara_pick_place: the vision-guided pick and place of seed 001, section V.B. Each cycle
     finds the round hole in region B and a cylinder in region A with the fixed camera, picks the
     cylinder and puts it in the hole; the arm stays out of the camera's view while it looks. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="shift">
      <MoveTo name="arm out of the camera's view" joints="clear"/>
      <KeepRunningUntilFailure>
        <SubTree ID="Placement" name="placement"/>
      </KeepRunningUntilFailure>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Placement">
    <Sequence>
      <!-- The hole's rim lies in the calibrated plane (the plate's top face): height 0. The cup lets
           go with the cylinder standing on the table in the hole, its top 30 mm up. -->
      <LocateHole name="find the hole in region B" region="{@region_b}" diameter_mm="22" tolerance_mm="1"
                  z_mm="30" pose="{place}"/>
      <!-- A cylinder's top face is 22 mm above the plate's top face. -->
      <LocateCylinder name="find a cylinder in region A" region="{@region_a}" diameter_mm="20" tolerance_mm="1"
                      height_mm="22" z_mm="30" pose="{pick}"/>
      <MoveTo name="over the table" joints="over_table"/>
      <Pick name="pick the cylinder" pose="{pick}" approach_mm="40"/>
      <Place name="put it in the hole" pose="{place}" approach_mm="40"/>
      <MoveTo name="out of the camera's view" joints="clear"/>
    </Sequence>
  </BehaviorTree>
</root>
