"""dvao.viewer"""
