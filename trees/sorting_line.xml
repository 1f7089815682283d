<?xml version="1.0" encoding="UTF-8"?>
<!-- The sorting line of paper 002: one master tree and three slave trees ticking together.
     The master takes the nearest object whose conveyor is free, puts it on the conveyor of its shape
     and tells that conveyor's slave where to wait (FC16 joint angles) and the object's type (FC06).
     Each slave waits for its proximity sensor, reads the type, picks the object and places it in the
     bin of its size. A conveyor carries one object at a time (its slave has one type register); the
     slave frees it when the object is in its bin. A slave in fault holds its own conveyor only: its
     tree retries, the other trees keep working. docs/sorting-line.md describes the station. -->
<root BTCPP_format="4" main_tree_to_execute="Line">
  <BehaviorTree ID="Line">
    <Parallel name="the line" success_count="-1" failure_count="-1">
      <SubTree ID="Master" name="master" _autoremap="true"/>
      <SubTree ID="Slave" name="slave 1" slave="conveyor_1" free="{c1_free}" type="{type_1}" size="{size_1}" height="{height_1}" part="{part_1}"/>
      <SubTree ID="Slave" name="slave 2" slave="conveyor_2" free="{c2_free}" type="{type_2}" size="{size_2}" height="{height_2}" part="{part_2}"/>
      <SubTree ID="Slave" name="slave 3" slave="conveyor_3" free="{c3_free}" type="{type_3}" size="{size_3}" height="{height_3}" part="{part_3}"/>
    </Parallel>
  </BehaviorTree>

  <BehaviorTree ID="Master">
    <Sequence>
      <MoveHome name="home, out of the cameras' view" robot="master" joints="home"/>
      <KeepRunningUntilFailure>
        <Fallback>
          <Sequence name="one object">
            <WaitForDigitalInput name="wait for an object" io="table" signal="object_present" level="true"/>
            <Script name="free conveyors" code="accept := (c1_free ? '1;' : '') .. (c2_free ? '2;' : '') .. (c3_free ? '3;' : '')"/>
            <ScriptCondition name="a conveyor is free" code="accept != ''"/>
            <MoveHome name="home (out of view; and where a cycle that did not finish left it)" robot="master" joints="home"/>
            <LocateObjects3D name="locate in 3D" left="left_camera" right="right_camera" objects="{objects}"/>
            <ClassifyObject name="classify" objects="{objects}" accept="{accept}" pose="{pick}" shape="{shape}" size="{size}" type="{type}" conveyor="{conveyor}" height_mm="{height}"/>
            <Pick name="pick" robot="master" gripper="master_cup" pose="{pick}" approach_mm="40"/>
            <RecordPart name="record: picked" action="begin" part="{part}" part_type="{shape}" location="master_cup" step="picked"/>
            <Switch3 name="conveyor by shape" variable="{conveyor}" case_1="1" case_2="2" case_3="3">
              <SubTree ID="ToConveyor" name="to conveyor 1" over="over_1" drop="drop_1" slave="conveyor_1" free="{c1_free}" told_type="{type_1}" told_size="{size_1}" told_height="{height_1}" told_part="{part_1}" type="{type}" size="{size}" height="{height}" part="{part}"/>
              <SubTree ID="ToConveyor" name="to conveyor 2" over="over_2" drop="drop_2" slave="conveyor_2" free="{c2_free}" told_type="{type_2}" told_size="{size_2}" told_height="{height_2}" told_part="{part_2}" type="{type}" size="{size}" height="{height}" part="{part}"/>
              <SubTree ID="ToConveyor" name="to conveyor 3" over="over_3" drop="drop_3" slave="conveyor_3" free="{c3_free}" told_type="{type_3}" told_size="{size_3}" told_height="{height_3}" told_part="{part_3}" type="{type}" size="{size}" height="{height}" part="{part}"/>
              <AlwaysFailure name="no such conveyor"/>
            </Switch3>
            <MoveHome name="back home" robot="master" joints="home"/>
          </Sequence>
          <Sequence name="after a cycle that did not finish">
            <Inverter name="the cup is empty (else the master stops: a part in hand needs the operator)">
              <PartHeld gripper="master_cup"/>
            </Inverter>
            <Sleep name="look again soon" msec="1000"/>
          </Sequence>
        </Fallback>
      </KeepRunningUntilFailure>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="ToConveyor">
    <Sequence>
      <MoveTo name="over the conveyor" robot="master" joints="{over}"/>
      <Place name="put it on the belt" robot="master" gripper="master_cup" pose="{drop}" approach_mm="50"/>
      <Script name="the conveyor is taken" code="free := false; told_type := type; told_size := size; told_height := height; told_part := part"/>
      <RecordPart name="record: on the conveyor" action="step" part="{part}" step="on conveyor" location="{slave}"/>
      <ForceSuccess name="the object is on its belt either way: the slave's tree sends the type again with the pick">
        <TellSlave name="tell the slave: wait above it, its type" slave="{slave}" pose="ready" dz_mm="{height}" type="{type}"/>
      </ForceSuccess>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Slave">
    <KeepRunningUntilFailure>
      <Fallback>
        <Sequence name="one object">
          <ScriptCondition name="an object is on the way" code="!free"/>
          <WaitSlaveObject name="wait for the proximity sensor" slave="{slave}" level="true" timeout_ms="20000"/>
          <Script name="read the type" code="bin := 'bin_' .. type; place := slave .. '/bin_' .. type"/>
          <TellSlave name="pick" slave="{slave}" pose="pick" dz_mm="{height}" type="{type}"/>
          <WaitSlaveDone name="picked" slave="{slave}" timeout_ms="10000"/>
          <TellSlave name="place by size" slave="{slave}" pose="{bin}"/>
          <WaitSlaveDone name="placed" slave="{slave}" timeout_ms="10000"/>
          <WaitSlaveObject name="the belt is clear" slave="{slave}" level="false" timeout_ms="1000"/>
          <RecordPart name="record: sorted" action="finish" part="{part}" verdict="{size}" destination="{place}"/>
          <Script name="the conveyor is free" code="free := true"/>
        </Sequence>
        <Sleep name="wait a moment" msec="200"/>
      </Fallback>
    </KeepRunningUntilFailure>
  </BehaviorTree>
</root>
