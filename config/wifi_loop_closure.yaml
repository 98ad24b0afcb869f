# Parameters of wifi_loop_closure, valid for all of its nodes (`/**`).
# Names, ranges and descriptions: wifi_loop_closure/*/params.py and docs/parameters.md.
/**:
  ros__parameters:
    fingerprint:
      min_rssi_dbm: -120.0
      max_age_s: 2.5
      bssid_allow: []
      bssid_deny: []
      drop_locally_administered: false
      min_access_points: 3
      max_access_points: 1024
    similarity:
      formula: geometric
      sigma_db: 8.0
    keyframes:
      min_spacing_m: 0.0
      odom_buffer_s: 60.0
      max_wait_s: 2.0
      max_waiting_fingerprints: 1000
      max_odom_gap_s: 1.0
      max_stamp_jump_s: 30.0
      stamp_jump_confirmations: 5
    detection:
      min_accumulated_distance_m: 50.0
      min_similarity: 0.3
      threshold_mode: fixed
      adaptive_far_m: 20.0
      adaptive_far_quantile: 0.01
      adaptive_candidate_fraction: 0.25
      adaptive_min_near_pairs: 20
      adaptive_min_far_pairs: 2000
      max_candidates: 5
    verification:
      window_size: 20
      window_length_m: 0.0
      k_nearest: 2
      max_mean_residual_m: 3.0
      min_matched_pairs: 14
      min_overlap_m: 0.0
      min_overlap_pairs: 6
      min_overlap_window_fraction: 0.7
      min_node_similarity: 0.0
      min_track_spread_m: 1.0
      min_mean_match_similarity: 0.4
      adaptive_match_fraction: 0.5
      inlier_residual_m: 4.0
      forward_backward: true
      max_fb_translation_m: 2.0
      max_fb_yaw_rad: 0.2
      cov_floor_xy_m: 0.1
      cov_spacing_factor: 0.41
      cov_spacing_mode: isotropic
      cov_slide_spread_factor: 0.0
      spacing_per_place: false
      max_yaw_sigma_rad: 0.087
      yaw_budget_rad: 0.0
      cov_floor_yaw_rad: 0.01
      nms_radius_keyframes: 10
      nms_agreement_m: 1.5
      nms_rank: residual
      min_agreeing_closures: 4
      odometry_gate_probability: 0.99
    relocalisation:
      enabled: true
      candidates_per_keyframe: 5
      min_travel_m: 12.0
      max_track_m: 80.0
      inlier_m: 3.0
      max_mean_residual_m: 2.0
      min_inliers: 6
      min_inlier_fraction: 0.6
      min_ambiguity_ratio: 1.5
      confirm_travel_m: 6.0
      agreement_m: 2.0
      tentative_sigma_floor_m: 1.5
      similarity_bar_from_map: true
    evaluation:
      max_position_error_m: 3.0
      max_yaw_error_deg: 10.0
      revisit_radius_m: 3.0
      ate_alignment: se2
      rpe_delta_m: 10.0
      max_time_diff_s: 0.1
      gt_max_gap_s: 1.0
    backend:
      prior_sigma_xy_m: 0.01
      prior_sigma_yaw_rad: 0.01
      odom_sigma_xy_min_m: 0.01
      odom_sigma_xy_per_m: 0.02
      odom_sigma_yaw_min_rad: 0.001
      odom_sigma_yaw_per_m: 0.001
      odom_sigma_yaw_per_rad: 0.02
      loop_sigma_xy_min_m: 0.5
      loop_sigma_yaw_min_rad: 1.0
      odom_noise_scale: adaptive
      odom_noise_scale_prior: 4.0
      robust_kernel: cauchy
      robust_kernel_scale: 3.0
      loop_extra_iterations: 1
      update_every_keyframes: 20
      loop_update_every_keyframes: 200
      relinearize_threshold: 0.1
      relinearize_skip: 1
      max_pending_closures: 100
    scanner:
      backend: iw
      interface: wlan0
      frame_id: wifi
      period_s: 5.0
      scan_timeout_s: 30.0
      iw_use_dump: false
      iw_dump_fallback: true
      iw_executable: iw
      nmcli_executable: nmcli
      iwlist_executable: iwlist
      airodump_executable: airodump-ng
      airodump_csv_path: ''
      airodump_channels: ''
      airodump_band: bg
      airodump_write_interval_s: 1
      airodump_extra_args: []
      airodump_poll_s: 0.2
      airodump_stale_after_s: 10.0
      set_monitor_mode: false
      ip_executable: ip
      tz: local
      channel_numbering: auto
      backoff_min_s: 1.0
      backoff_max_s: 60.0
    ros:
      odom_type: odometry
      input_reliability: reliable
      odom_frame: odom
      map_frame: map
      publish_markers: true
      publish_lio_sam: false
      publish_tf: true
      tf_rate_hz: 20.0
      path_period_s: 1.0
      backend_flush_period_s: 0.5
      tf_future_dating_s: 0.2
      odom_timeout_s: 1.0
      expected_scan_period_s: 5.0
      fingerprint_timeout_periods: 3.0
      map_path: ''
      status_period_s: 1.0
