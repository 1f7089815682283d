<?xml version="1.0" encoding="UTF-8"?>
<!-- Station pcb_repair (seed 000; docs/pcb-station.md). One board: wait for it on the fixture, then
     for every component its board file flags for removal: move the camera above the component's
     nominal place, centre it by visual servoing (its X/Y), measure the depth to the board with the
     two lasers (Z), desolder it and lift it off, drop it in the scrap bin, check with the camera
     that it is gone from the board, and commit its part record. A component that fails any step is recorded with
     the step's reason and left on the board; the station goes on with the next one. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="one board">
      <SetDigitalOutput name="lasers off" io="tool_io" signal="lasers" value="false"/>
      <SetDigitalOutput name="hot air off" io="tool_io" signal="hot_air" value="false"/>
      <!-- A fresh board: the last one taken away (DI-7 off), then, with the arm parked out of the
           operator's way, the next one put down (DI-7 on). -->
      <WaitForDigitalInput name="wait until the fixture is empty" io="robot" signal="di7" level="false"/>
      <MoveTo name="park" pose="park"/>
      <WaitForDigitalInput name="wait for a board" io="robot" signal="di7" level="true"/>
      <Script name="from its first component" code="index := 0"/>
      <ForceSuccess name="the job is done when no component is left">
        <KeepRunningUntilFailure name="every component to remove">
          <Sequence name="next one">
            <NextComponent name="next component"/>
            <SubTree ID="RemoveComponent" name="remove it" _autoremap="true"/>
          </Sequence>
        </KeepRunningUntilFailure>
      </ForceSuccess>
      <MoveTo name="park again" pose="park"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="RemoveComponent">
    <Fallback name="remove, or record why not">
      <Sequence name="remove">
        <MoveAbove name="camera above its nominal place" target="{target}" point="camera"
                   height_mm="{inspect_depth_mm}" surface_z="{nominal_z}"/>
        <IBVSAlign name="align over it" target="{target}" size="{size}" surface_z="{nominal_z}"
                   tracker="{tracker}" converged_px="{servo_converged_px}" max_step_px="{servo_max_step_px}"
                   max_iterations="{servo_max_iterations}" x="{x}" y="{y}" position="{position}" iterations="{iterations}"
                   align_time_s="{align_time_s}" iteration="{iteration}" error_px="{error_px}"
                   result="{aligned}"/>
        <RecordStep name="record where it is" step="aligned" located="{aligned}"/>
        <LaserDepth name="laser depth" nominal_z="{nominal_z}" surface_z="{surface_z}" depth_mm="{depth_mm}"
                    result="{measured}"/>
        <RecordStep name="record the depth" step="measured" measurement="{measured}"/>
        <Desolder name="desolder and lift" target="{position}" surface_z="{surface_z}" height_mm="{height_mm}"
                  profile="{profile}" lifted="{lifted}"/>
        <RecordStep name="record the lift" step="lifted" location="nozzle"/>
        <MoveTo name="over the scrap bin" pose="scrap"/>
        <SetVacuum name="drop it" gripper="vacuum" on="false"/>
        <RecordStep name="record the drop" step="dropped" location="scrap"/>
        <MoveAbove name="camera above its place" target="{position}" point="camera"
                   height_mm="{inspect_depth_mm}" surface_z="{surface_z}"/>
        <VerifyRemoved name="is it gone" target="{position}" size="{size}" surface_z="{surface_z}"/>
        <RecordComponent name="removed" verdict="removed"/>
      </Sequence>
      <RecordComponent name="not removed" verdict="failed"/>
    </Fallback>
  </BehaviorTree>
</root>
